"""Joint goals on the table's fixtures (and the kitchen's drawers and knobs): drawers are taken by
the handle from the front and pulled/pushed along the slide, a low drawer is pushed shut with the
closed hand, knobs are taken by their bar from above and turned with the wrist, doors on a
vertical hinge are pushed shut (:mod:`.doors`)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gdbench.geometry import rot_z, wrap_half_pi
from gdbench.geometry import rotation_angle as angle_of
from gdbench.policies.expert.doors import DoorClose, is_door
from gdbench.policies.expert.motion import CLOSE, JOINT_SKILLS, OPEN, Goal, Hand, Phase, Scene, Step
from gdbench.suites.goals import JOINT_STATES


def openness(spec: dict[str, Any], q: float) -> float:
    """A part's joint position as openness: 0 closed .. 1 open."""
    return (q - spec["closed"]) / (spec["opened"] - spec["closed"])


def joint_done(spec: dict[str, Any], pred: str, q: float, margin: float) -> bool:
    """The joint is ``margin`` past the goal predicate's threshold (:data:`JOINT_STATES`; on ranges:
    RoboCasa's absolute ones)."""
    rng = spec["on_range"]
    if rng is not None and pred in ("TurnOn", "TurnOff"):
        if pred == "TurnOn":
            return rng[0] + margin <= q <= rng[1] - margin
        return q < rng[0] - margin or q > rng[1] + margin
    x = (q - spec["closed"]) / (spec["opened"] - spec["closed"])
    compare, threshold = JOINT_STATES[pred]
    return x >= threshold + margin if compare == "ge" else x <= threshold - margin


def push_shut(hand: Hand, ph: Phase, pos: np.ndarray, handle: np.ndarray, u: np.ndarray, opened: float) -> Step:
    """Push a low drawer shut (too close to the table for the level handle grasp, whose fingers
    close vertically): the closed hand points down in front of the handle bar and pushes it along
    the slide until the drawer is shut (the bar must stand out further than anything above it)."""
    u = u / np.linalg.norm(u)
    yaw = wrap_half_pi(math.atan2(u[0], -u[1]) - hand.axis0)  # fingers side by side along the bar
    r_des = rot_z(yaw) @ hand.r0
    ph.steps += 1
    front = handle + 0.06 * u
    if ph.name == "approach":
        hand.speed = 1.0
        goal = np.array([front[0], front[1], max(handle[2] + 0.12, pos[2])])
        if np.linalg.norm(goal[:2] - pos[:2]) < 0.015 or ph.steps > 80:
            ph.enter("reach")
        return goal, r_des, CLOSE
    if ph.name == "reach":
        hand.speed = 0.6
        goal = np.array([front[0], front[1], handle[2] + 0.002])
        if abs(pos[2] - goal[2]) < 0.008 or ph.steps > 60:
            ph.enter("move")
        return goal, r_des, CLOSE
    if ph.name == "move":
        hand.speed = 0.5
        goal = handle - 0.05 * u
        goal[2] = handle[2] + 0.002
        if opened <= JOINT_SKILLS["Close"][1] or ph.steps > 120:
            ph.enter("retreat_joint")
        return goal, r_des, CLOSE
    if ph.name == "retreat_joint":
        if ph.steps >= 10:
            ph.next_goal()
        return pos + 0.03 * u + np.array([0, 0, 0.03]), r_des, CLOSE
    raise AssertionError(f"unknown phase {ph.name}")


class TableJoints:
    """Drawers (grasped, or pushed shut when low), knobs and closing doors; serves every joint goal it
    is given (the table's skill set, and the kitchen's after its own)."""

    def __init__(self) -> None:
        self.knob_yaw = 0.0
        self.door = DoorClose()

    def step(self, scene: Scene, hand: Hand, ph: Phase, goal: Goal, pos: np.ndarray, rot: np.ndarray) -> Step:
        pred, fixture, part = goal.pred, goal.subject, goal.region
        spec = scene.objects[fixture]["parts"][part]
        ppos, prot, q = scene.part(fixture, part)
        x = openness(spec, q)
        sign, stop = JOINT_SKILLS[pred]
        handle = ppos + prot @ np.asarray(spec["handle"])
        fixture_rot = scene.rot(fixture)
        if is_door(spec):
            return self.door.step(scene, hand, ph, goal, pos, x)
        bottom = float(scene.priv[fixture][2]) + scene.objects[fixture]["bottom"]
        if spec["joint"] == "slide" and pred == "Close" and handle[2] - bottom < 0.10:
            return push_shut(hand, ph, pos, handle, fixture_rot @ np.asarray(spec["axis"]), x)
        ph.steps += 1
        done = x >= stop if sign > 0 else x <= stop
        if spec["joint"] == "slide":
            u = fixture_rot @ np.asarray(spec["axis"])  # the direction the part opens
            # hand pointing into the fixture (-u), fingers closing vertically across the bar
            z_h = -u / np.linalg.norm(u)
            x_h = np.array([0.0, 0.0, 1.0])
            r_des = np.column_stack([x_h, np.cross(z_h, x_h), z_h])
            pre = handle + 0.10 * u
        else:
            axis = fixture_rot @ np.asarray(spec["axis"])
            bar = prot[:, spec["handle_axis"]]
            closing = math.atan2(bar[1], bar[0]) + math.pi / 2  # fingers close across the bar
            if ph.name in ("approach", "reach", "grip"):
                self.knob_yaw = wrap_half_pi(closing - hand.axis0)
            r_des = rot_z(self.knob_yaw) @ hand.r0
            pre = handle + np.array([0.0, 0.0, 0.08])
        if ph.name == "approach":
            hand.speed = 1.0
            if not done and ph.steps <= 45 and angle_of(r_des @ rot.T) > 0.6:  # see the pick's approach
                return (hand.toward_home(pos), rot, OPEN) if hand.far_from_home(pos) else (pos, r_des, OPEN)
            if done:
                ph.enter("retreat_joint")
            elif np.linalg.norm(pre - pos) < 0.02 or ph.steps > 80:
                ph.enter("reach")
            return pre, r_des, OPEN
        if ph.name == "reach":
            hand.speed = 0.6
            err = handle - pos
            if spec["joint"] == "slide":  # an offset along the bar does not matter for the grasp
                bar = prot[:, spec["handle_axis"]]
                err = err - (err @ bar) * bar * (abs(err @ bar) < 0.025)
            if np.linalg.norm(err) < 0.006 or ph.steps > 40:
                ph.enter("grip")
            return handle, r_des, OPEN
        if ph.name == "grip":
            if ph.steps >= 8:
                ph.enter("move")
            return handle, r_des, CLOSE
        if ph.name == "move":
            hand.speed = 0.5
            if done or ph.steps > 120:
                ph.enter("release_joint")
            if spec["joint"] == "slide":
                return handle + sign * 0.04 * u, r_des, CLOSE
            self.knob_yaw += sign * 0.08 * (1 if axis[2] > 0 else -1)
            return handle, rot_z(self.knob_yaw) @ hand.r0, CLOSE
        if ph.name == "release_joint":
            if ph.steps >= 4:
                ph.enter("retreat_joint")
            return pos, rot, OPEN
        if ph.name == "retreat_joint":
            if ph.steps >= (16 if spec["joint"] == "slide" else 10):
                ph.next_goal()
            # back off the handle, then (drawers) rise above the drawer front so that the next
            # motion cannot catch it (the step that ends the goal already counts from 0 again)
            away = (0.07 * u + (0.1 if ph.steps > 5 else 0.0) * np.array([0.0, 0.0, 1.0])
                    if spec["joint"] == "slide" else np.array([0.0, 0.0, 0.06]))
            return handle + away, rot, OPEN
        raise AssertionError(f"unknown phase {ph.name}")
