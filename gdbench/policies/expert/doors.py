"""Doors on a vertical hinge. Closing: push the outer face near the free edge round along the
closing arc. Opening (kitchens): pinch the handle bar from above, pull it round until the door
stands about 50 degrees open, then push the inner face round to (nearly) fully open. Both pushes
are the same motion (:func:`push_leaf`): rise above the door, come down beside the face
(fingertips just below the door's top edge, so hand and arm stay above the door), keep the hand a
little ahead of the door on the arc until it is done, back away along the face normal."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gdbench.geometry import rot_z, wrap_half_pi
from gdbench.policies.expert.motion import (
    CLOSE,
    JOINT_SKILLS,
    OPEN,
    Goal,
    Hand,
    Phase,
    Scene,
    Step,
    rot_axis,
    rotate,
)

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


def push_leaf(hand: Hand, ph: Phase, pos: np.ndarray, leaf: Leaf, r_des: np.ndarray, *, face: float,
              radius: float, stand_off: float, to_angle: float, done: bool, rise: str, risen: float,
              step_out: float, over_tol: float) -> Step:
    """The face-pushing phases: ``rise`` (the phase's name: the closing skill starts with it), then
    ``door_over``, ``door_down``, ``door_push`` (towards the leaf at ``to_angle``, until ``done``) and
    ``door_retreat``. The hand works ``radius`` from the hinge on the ``face`` side, standing
    ``stand_off`` off the face before the push; while rising it steps ``step_out`` off the outer face
    (until 3 cm above the top) and rises until ``risen`` above the top."""
    d, n = leaf.at(leaf.angle)
    top = leaf.top
    beside = leaf.hinge + radius * d + (face * stand_off) * n
    if ph.name == rise:
        hand.speed = 1.0
        goal = np.array([pos[0], pos[1], top + 0.07])
        if step_out and pos[2] < top + 0.03:
            goal = goal + step_out * n
        if pos[2] > top + risen or ph.steps > 40:
            ph.enter("door_over")
        return goal, r_des, CLOSE
    if ph.name == "door_over":
        goal = np.array([beside[0], beside[1], top + 0.07])
        if np.linalg.norm(goal[:2] - pos[:2]) < over_tol or ph.steps > 80:
            ph.enter("door_down")
        return goal, r_des, CLOSE
    if ph.name == "door_down":
        hand.speed = 0.7
        goal = np.array([beside[0], beside[1], leaf.push_z])
        if abs(pos[2] - leaf.push_z) < 0.012 or ph.steps > 60:
            ph.enter("door_push")
        return goal, r_des, CLOSE
    if ph.name == "door_push":
        hand.speed = 0.5
        d2, n2 = leaf.at(to_angle)
        goal = leaf.hinge + radius * d2 + (face * 0.005) * n2
        goal[2] = leaf.push_z
        if done or ph.steps > 160:
            ph.enter("door_retreat")
        return goal, r_des, CLOSE
    if ph.name == "door_retreat":
        if ph.steps >= 10:
            ph.next_goal()
        return pos + (face * 0.04) * n + np.array([0, 0, 0.02]), r_des, CLOSE
    raise AssertionError(f"unknown phase {ph.name}")


class DoorClose:
    """Close a door by pushing its outer face near the free edge (closed loop on the door angle)."""

    def __init__(self) -> None:
        self.yaw = 0.0

    def step(self, scene: Scene, hand: Hand, ph: Phase, goal: Goal, pos: np.ndarray, opened: float) -> Step:
        if goal.pred != "Close":
            raise ValueError(f"the scripted expert can only close doors, not {goal.pred} ({goal.subject}.{goal.region})")
        leaf = Leaf(scene, goal.subject, goal.region)
        d, _ = leaf.at(leaf.angle)
        want = math.atan2(d[1], d[0]) - hand.axis0
        prev = want if ph.name == "approach" else self.yaw
        self.yaw = prev + wrap_half_pi(want - prev)
        r_des = rot_z(self.yaw) @ hand.r0
        ph.steps += 1
        return push_leaf(hand, ph, pos, leaf, r_des, face=OUTER, radius=0.75 * abs(leaf.spec["handle"][1]),
                         stand_off=0.09, to_angle=max(leaf.angle - 0.3, -0.15),
                         done=opened <= JOINT_SKILLS["Close"][1], rise="approach", risen=0.04, step_out=0.0,
                         over_tol=0.02)


class DoorOpen:
    """Open a door: pinch the top of its handle bar from above (fingers closing along the door), pull
    it round the hinge (the hand turning with the door) until it stands about 50 degrees open, let
    go, rise over the door's top edge to its inner side and push the inner face near the top (the
    hand's body above the door) round until it is open."""

    def __init__(self) -> None:
        self.yaw: float | None = None  # the hand's yaw along the door, unwrapped over the goal

    def step(self, scene: Scene, hand: Hand, ph: Phase, goal: Goal, pos: np.ndarray, done: bool) -> Step:
        leaf = Leaf(scene, goal.subject, goal.region)
        spec, hinge, angle = leaf.spec, leaf.hinge, leaf.angle
        zaxis = np.array([0.0, 0.0, leaf.s])
        width = abs(spec["handle"][1]) + 0.035
        d, n = leaf.at(angle)
        ph.steps += 1
        yaw_door = math.atan2(d[1], d[0]) - hand.axis0  # fingers closing along the door
        prev = yaw_door if self.yaw is None else self.yaw
        self.yaw = prev + wrap_half_pi(yaw_door - prev)
        r_door = rot_z(self.yaw) @ hand.r0
        grip_pt = hinge + leaf.prot @ np.asarray(spec["handle"], dtype=np.float64) + np.array([0.0, 0.0, 0.05])
        # while pinching the bar, the hand leans its fingertips 14 degrees towards the door: the wrist
        # above (offset towards it) then clears the door's face
        lean = -0.25 if float(np.cross(d, [0.0, 0.0, -1.0]) @ n) > 0 else 0.25
        r_pinch = rot_axis(d, lean) @ r_door
        if ph.name == "approach":
            hand.speed = 1.0
            if done:
                ph.enter("door_retreat")
            elif angle > 0.7:
                ph.enter("door_rise")  # open far enough already: push it round
            above = grip_pt + np.array([0.0, 0.0, 0.06])
            if np.linalg.norm(above - pos) < 0.015 or ph.steps > 100:
                ph.enter("door_reach")
            return above, r_pinch, OPEN
        if ph.name == "door_reach":
            hand.speed = 0.5
            if np.linalg.norm(grip_pt - pos) < 0.006 or ph.steps > 50:
                ph.enter("door_grip")
            return grip_pt, r_pinch, OPEN
        if ph.name == "door_grip":
            if ph.steps >= 8:
                ph.enter("door_pull")
            return grip_pt, r_pinch, CLOSE
        if ph.name == "door_pull":
            hand.speed = 0.5
            if angle > 0.9 or done or ph.steps > 150:
                ph.enter("door_release")
            lead = 0.25
            ahead = hinge + rotate(grip_pt - hinge, zaxis, lead)
            return ahead, rot_z(leaf.s * lead) @ r_pinch, CLOSE
        if ph.name == "door_release":
            if ph.steps >= 6:
                # the bar slipped out before the door came round far enough: take it again
                ph.enter("door_rise" if angle > 0.35 else "approach")
            return pos, r_pinch, OPEN
        result = push_leaf(hand, ph, pos, leaf, r_door, face=INNER, radius=0.6 * width, stand_off=0.03,
                           to_angle=min(angle + 0.3, spec["limits"][1] - spec["closed"]), done=done,
                           rise="door_rise", risen=0.05, step_out=0.04, over_tol=0.015)
        if ph.finished:
            self.yaw = None
        return result
