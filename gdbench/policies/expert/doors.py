"""Doors on a vertical hinge. Closing: push the outer face near the free edge round along the
closing arc. Opening (kitchens): pinch the handle bar from above, pull it round until the door
stands about 50 degrees open, then push the inner face round to (nearly) fully open. Both pushes
are the same motion (:func:`leaf_push_phases`): rise above the door, come down beside the face
(fingertips just below the door's top edge, so hand and arm stay above the door), keep the hand a
little ahead of the door on the arc until it is done, back away along the face normal."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gdbench.geometry import rot_z, wrap_half_pi
from gdbench.policies.expert.motion import (
    CLOSE,
    JOINT_SKILLS,
    OPEN,
    Goal,
    Hand,
    Scene,
    Step,
    rot_axis,
    rotate,
)
from gdbench.policies.expert.phases import Ladder, Phase, Progress, SkillStep, held

OUTER, INNER = 1.0, -1.0  # the face of the door the hand pushes (the sign along its outer normal)


def is_door(spec: dict[str, Any]) -> bool:
    """A part on a hinge with its handle far from the axis (not a knob): a door."""
    return bool(spec["joint"] == "hinge" and math.hypot(spec["handle"][0], spec["handle"][1]) > 0.05)


class Leaf:
    """A door's geometry at this step: hinge, joint position, top edge and the leaf's direction."""

    def __init__(self, scene: Scene, fixture: str, part: str) -> None:
        self.spec = spec = scene.objects[fixture]["parts"][part]
        self.hinge, self.prot, self.q = scene.part(fixture, part)
        self.fr = scene.rot(fixture)
        self.s = 1.0 if (self.fr @ np.asarray(spec["axis"], dtype=np.float64))[2] > 0 else -1.0
        self.side = 1.0 if spec["handle"][1] > 0 else -1.0  # the door runs along the part's +y or -y
        self.top = float(scene.priv[fixture][2]) + scene.objects[fixture]["top"]
        self.push_z = self.top - 0.045  # fingertips just below the door's top edge
        self.angle = self.q - spec["closed"]

    def at(self, angle: float) -> tuple[np.ndarray, np.ndarray]:
        """Unit vectors along the door from the hinge and its outer normal, ``angle`` from closed."""
        rr = self.fr @ rot_z(self.s * angle)
        return self.side * rr[:, 1], -rr[:, 0]


class LeafStep(SkillStep):
    """Pushing a door's face round (:func:`leaf_push_phases`): the hand works ``radius`` from the
    hinge on the ``face`` side, standing ``stand_off`` off the face before the push, which goes
    towards the leaf at ``to_angle`` until ``done``; while rising it steps ``step_out`` off the outer
    face (until 3 cm above the top) and rises until ``risen`` above the top; it is over the push
    point within ``over_tol``."""

    def __init__(self, scene: Scene, hand: Hand, ph: Progress, goal: Goal, pos: np.ndarray, leaf: Leaf,
                 r_des: np.ndarray, *, face: float, radius: float, stand_off: float, to_angle: float, done: bool,
                 risen: float, step_out: float, over_tol: float) -> None:
        super().__init__(scene, hand, ph, goal, pos)
        self.leaf, self.r_des, self.face, self.radius, self.to_angle = leaf, r_des, face, radius, to_angle
        self.done, self.risen, self.step_out, self.over_tol = done, risen, step_out, over_tol
        self.d, self.n = leaf.at(leaf.angle)
        self.beside = leaf.hinge + radius * self.d + (face * stand_off) * self.n


def _rise(c: LeafStep) -> Step:
    goal = np.array([c.pos[0], c.pos[1], c.leaf.top + 0.07])
    if c.step_out and c.pos[2] < c.leaf.top + 0.03:
        goal = goal + c.step_out * c.n
    return goal, c.r_des, CLOSE


def _over(c: LeafStep) -> np.ndarray:
    return np.array([c.beside[0], c.beside[1], c.leaf.top + 0.07])


def _push_round(c: LeafStep) -> Step:
    d2, n2 = c.leaf.at(c.to_angle)
    goal = c.leaf.hinge + c.radius * d2 + (c.face * 0.005) * n2
    goal[2] = c.leaf.push_z
    return goal, c.r_des, CLOSE


def leaf_push_phases(rise: str) -> tuple[Phase[LeafStep], ...]:
    """The face-pushing phases: ``rise`` (the phase's name: the closing skill starts with it), then
    ``door_over``, ``door_down``, ``door_push`` and ``door_retreat``."""
    return (
        Phase(rise, _rise, speed=1.0, exit=lambda c: c.pos[2] > c.leaf.top + c.risen, timeout=40, then="door_over"),
        Phase("door_over", lambda c: (_over(c), c.r_des, CLOSE), timeout=80, then="door_down",
              exit=lambda c: np.linalg.norm(_over(c)[:2] - c.pos[:2]) < c.over_tol),
        Phase("door_down", lambda c: (np.array([c.beside[0], c.beside[1], c.leaf.push_z]), c.r_des, CLOSE),
              speed=0.7, exit=lambda c: abs(c.pos[2] - c.leaf.push_z) < 0.012, timeout=60, then="door_push"),
        Phase("door_push", _push_round, speed=0.5, exit=lambda c: c.done, timeout=160, then="door_retreat"),
        Phase("door_retreat", lambda c: (c.pos + (c.face * 0.04) * c.n + np.array([0, 0, 0.02]), c.r_des, CLOSE),
              exit=held(10)),
    )


DOOR_CLOSE: Ladder[LeafStep] = Ladder(*leaf_push_phases("approach"))


@dataclass
class DoorClose:
    """Close a door by pushing its outer face near the free edge (closed loop on the door angle).
    One lives for one goal."""

    yaw: float = 0.0  # the hand's yaw along the door, unwrapped over the goal

    def step(self, scene: Scene, hand: Hand, ph: Progress, goal: Goal, pos: np.ndarray, opened: float) -> Step:
        if goal.pred != "Close":
            raise ValueError(f"the scripted expert can only close doors, not {goal.pred} ({goal.subject}.{goal.region})")
        leaf = Leaf(scene, goal.subject, goal.region)
        d, _ = leaf.at(leaf.angle)
        want = math.atan2(d[1], d[0]) - hand.axis0
        prev = want if ph.name == "approach" else self.yaw
        self.yaw = prev + wrap_half_pi(want - prev)
        r_des = rot_z(self.yaw) @ hand.r0
        ph.steps += 1
        c = LeafStep(scene, hand, ph, goal, pos, leaf, r_des, face=OUTER, radius=0.75 * abs(leaf.spec["handle"][1]),
                     stand_off=0.09, to_angle=max(leaf.angle - 0.3, -0.15), done=opened <= JOINT_SKILLS["Close"][1],
                     risen=0.04, step_out=0.0, over_tol=0.02)
        return DOOR_CLOSE.step(ph, c)


class OpenStep(LeafStep):
    """Opening a door: the pinch of its handle bar (``grip_pt``, the hand ``r_pinch``) before the push."""

    def __init__(self, scene: Scene, hand: Hand, ph: Progress, goal: Goal, pos: np.ndarray, leaf: Leaf,
                 r_door: np.ndarray, done: bool) -> None:
        spec, angle = leaf.spec, leaf.angle
        width = abs(spec["handle"][1]) + 0.035
        super().__init__(scene, hand, ph, goal, pos, leaf, r_door, face=INNER, radius=0.6 * width, stand_off=0.03,
                         to_angle=min(angle + 0.3, spec["limits"][1] - spec["closed"]), done=done, risen=0.05,
                         step_out=0.04, over_tol=0.015)
        self.grip_pt = leaf.hinge + leaf.prot @ np.asarray(spec["handle"], dtype=np.float64) + np.array([0.0, 0.0, 0.05])
        # while pinching the bar, the hand leans its fingertips 14 degrees towards the door: the wrist
        # above (offset towards it) then clears the door's face
        lean = -0.25 if float(np.cross(self.d, [0.0, 0.0, -1.0]) @ self.n) > 0 else 0.25
        self.r_pinch = rot_axis(self.d, lean) @ r_door
        self.above = self.grip_pt + np.array([0.0, 0.0, 0.06])

    def pull(self) -> Step:
        """The hand a little ahead of the bar on its arc round the hinge, turning with the door."""
        lead = 0.25
        zaxis = np.array([0.0, 0.0, self.leaf.s])
        ahead = self.leaf.hinge + rotate(self.grip_pt - self.leaf.hinge, zaxis, lead)
        return ahead, rot_z(self.leaf.s * lead) @ self.r_pinch, CLOSE


def _open_approach_exit(c: OpenStep) -> bool | str:
    if np.linalg.norm(c.above - c.pos) < 0.015:
        return True
    # already done, or open far enough already (then it is pushed round)
    return "door_retreat" if c.done else "door_rise" if c.leaf.angle > 0.7 else False


DOOR_OPEN: Ladder[OpenStep] = Ladder(
    Phase("approach", lambda c: (c.above, c.r_pinch, OPEN), speed=1.0, exit=_open_approach_exit, timeout=100,
          then="door_reach"),
    Phase("door_reach", lambda c: (c.grip_pt, c.r_pinch, OPEN), speed=0.5,
          exit=lambda c: np.linalg.norm(c.grip_pt - c.pos) < 0.006, timeout=50, then="door_grip"),
    Phase("door_grip", lambda c: (c.grip_pt, c.r_pinch, CLOSE), exit=held(8), then="door_pull"),
    Phase("door_pull", OpenStep.pull, speed=0.5, exit=lambda c: c.leaf.angle > 0.9 or c.done, timeout=150,
          then="door_release"),
    # the bar slipped out before the door came round far enough: take it again
    Phase("door_release", lambda c: (c.pos, c.r_pinch, OPEN),
          exit=lambda c: c.steps >= 6 and ("door_rise" if c.leaf.angle > 0.35 else "approach")),
    *leaf_push_phases("door_rise"),
)


@dataclass
class DoorOpen:
    """Open a door: pinch the top of its handle bar from above (fingers closing along the door), pull
    it round the hinge (the hand turning with the door) until it stands about 50 degrees open, let
    go, rise over the door's top edge to its inner side and push the inner face near the top (the
    hand's body above the door) round until it is open. One lives for one goal."""

    yaw: float | None = None  # the hand's yaw along the door, unwrapped over the goal

    def step(self, scene: Scene, hand: Hand, ph: Progress, goal: Goal, pos: np.ndarray, done: bool) -> Step:
        leaf = Leaf(scene, goal.subject, goal.region)
        d, _ = leaf.at(leaf.angle)
        ph.steps += 1
        yaw_door = math.atan2(d[1], d[0]) - hand.axis0  # fingers closing along the door
        prev = yaw_door if self.yaw is None else self.yaw
        self.yaw = prev + wrap_half_pi(yaw_door - prev)
        c = OpenStep(scene, hand, ph, goal, pos, leaf, rot_z(self.yaw) @ hand.r0, done)
        return DOOR_OPEN.step(ph, c)
