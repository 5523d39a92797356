"""What every skill of the scripted expert shares: gripper commands, the OSC servo, the hand's
frame and speed, and the privileged scene it reads (the phase tables skills are made of:
:mod:`.phases`).

Skills are small classes of these explicit inputs; none of them sees the simulator: poses come
from ``obs["privileged"]`` (:class:`Scene`), geometry from ``TaskInfo.objects``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from gdbench.geometry import mat_to_axis_angle, quat_to_mat

OPEN, CLOSE, HOLD = -1.0, 1.0, 0.0  # gripper commands
POS_SCALE = 0.05  # metres per unit of OSC position action
ROT_SCALE = 0.5  # radians per unit of OSC rotation action
HOME = (-0.10, 0.0, 1.0)  # world position of the hand at the (table) robot's home pose
TOP_DOWN = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
# joint goal -> (direction, openness at which the expert's skill stops: its own target, a margin
# past the predicate's threshold in gdbench.suites.goals.JOINT_STATES)
JOINT_SKILLS = {"Open": (1.0, 0.93), "Close": (-1.0, 0.03), "TurnOn": (1.0, 0.62), "TurnOff": (-1.0, 0.05)}

# what a skill returns for one step: the hand's target position, its wanted orientation (a matrix,
# or for the top-down pick skills a yaw about the top-down hand) and the gripper command
Step = tuple[np.ndarray, Any, float]


class Goal(NamedTuple):
    """One goal predicate of the task, as the expert works on it."""

    pred: str
    subject: str
    target: str
    region: str
    index: int  # its position in the task's goal list
    goals: tuple[tuple[str, str, str, str], ...]  # all goals of the task (regions shared between goals)


class Scene:
    """The privileged poses of one observation and the task's object geometry."""

    def __init__(self, objects: dict[str, dict[str, Any]], priv: dict[str, Any]) -> None:
        self.objects = objects
        self.priv = priv

    def pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """World position and rotation of an object or fixture."""
        p = np.asarray(self.priv[name], dtype=np.float64)
        return p[:3], quat_to_mat(p[3:])

    def rot(self, name: str) -> np.ndarray:
        """World rotation of a fixture."""
        return quat_to_mat(np.asarray(self.priv[name][3:7], dtype=np.float64))

    def part(self, fixture: str, part: str) -> tuple[np.ndarray, np.ndarray, float]:
        """World position, rotation and joint position of a fixture's moving part."""
        p = np.asarray(self.priv[f"{fixture}.{part}"], dtype=np.float64)
        return p[:3], quat_to_mat(p[3:7]), float(p[7])


@dataclass
class Hand:
    """The hand's reference frame (top-down orientation ``r0``, its closing direction ``axis0``),
    its home, its current rotation and the speed limit of the servo (shared by all skills)."""

    home: np.ndarray
    r0: np.ndarray = field(default_factory=lambda: TOP_DOWN.copy())
    axis0: float = math.atan2(TOP_DOWN[1, 0], TOP_DOWN[0, 0])
    rot: np.ndarray = field(default_factory=lambda: np.eye(3))
    speed: float = 1.0

    def toward_home(self, pos: np.ndarray) -> np.ndarray:
        """Towards the hand's home (in front of the robot, 20 cm above the table), never lower."""
        return np.array([self.home[0], self.home[1], max(self.home[2], pos[2])])

    def far_from_home(self, pos: np.ndarray) -> bool:
        return bool(np.linalg.norm(pos[:2] - self.home[:2]) > 0.08)

    def servo(self, pos: np.ndarray, rot: np.ndarray, target: np.ndarray, r_des: np.ndarray,
              grip: float) -> np.ndarray:
        """The 7-D OSC_POSE action (position delta, axis-angle delta, gripper) towards the target."""
        dp = (target - pos) / POS_SCALE
        n = np.linalg.norm(dp)
        if n > self.speed:
            dp *= self.speed / n
        dr = mat_to_axis_angle(r_des @ rot.T) / ROT_SCALE
        m = float(np.max(np.abs(dr)))
        if m > 1.0:
            dr /= m  # scale, not clip, so that a large turn stays about its own axis
        return np.concatenate([dp, dr, [grip]])


def rotate(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """``v`` turned by ``angle`` about the unit ``axis`` (Rodrigues)."""
    c, s = math.cos(angle), math.sin(angle)
    return v * c + np.cross(axis, v) * s + axis * float(axis @ v) * (1.0 - c)


def rot_axis(axis: np.ndarray, angle: float) -> np.ndarray:
    """The rotation matrix of ``angle`` about ``axis``."""
    axis = axis / np.linalg.norm(axis)
    return np.column_stack([rotate(e, axis, angle) for e in np.eye(3)])
