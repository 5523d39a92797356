"""Pushing an object without a grasp (a plate) along the table onto its target region."""

from __future__ import annotations

import math

import numpy as np

from gdbench.geometry import wrap_half_pi
from gdbench.policies.expert.motion import CLOSE, OPEN, Goal, Hand, Phase, Scene, Step
from gdbench.policies.expert.regions import target_center

HAND_CLEARANCE = 0.045  # the hand's half width across its fingers' travel, and a margin (m)


def obstructed(scene: Scene, subject: str, point: np.ndarray, floor: float) -> str | None:
    """The first fixture standing in the hand's way down to ``point`` (its footprint, an oriented
    box, within :data:`HAND_CLEARANCE` of the point and its top above ``floor`` + 2 cm). Objects
    that can move are not in the way: the fingers shove them aside on the way down."""
    for name, info in scene.objects.items():
        if name == subject or name not in scene.priv or not info.get("fixture"):
            continue
        pos, rot = scene.pose(name)
        # the official scenes' facts give the footprint's centre in the object's frame; gdbench's own
        # models are built about their frame, so without one it is the frame's axis at mid-height
        local_centre = info.get("center", (0.0, 0.0, 0.5 * (info["bottom"] + info["top"])))
        centre = pos + rot @ np.asarray(local_centre, dtype=np.float64)
        half = np.asarray(info["half_size"], dtype=np.float64)
        if centre[2] + half[2] < floor + 0.02:
            continue  # below the push (the table's own top)
        local = rot.T @ np.array([point[0] - centre[0], point[1] - centre[1], 0.0])
        if abs(local[0]) < half[0] + HAND_CLEARANCE and abs(local[1]) < half[1] + HAND_CLEARANCE:
            return name
    return None


class Push:
    """The closed fingers go down behind the object, on the line from the target through its centre,
    and drive it there, re-aiming as it goes; when it drifts off the line (or stops getting closer)
    the hand lifts and sets up again.

    Where a fixture stands behind the object (a plate before a cabinet, the gap narrower than the
    hand), the fingers go down inside its rim instead, just below the rim's top on the side facing
    the target, and drive it by pressing that side of the rim outwards; once the object has moved
    clear, the next set-up is behind it again."""

    def __init__(self) -> None:
        self.best = 0.0  # the smallest distance to the goal in this push, and the step it was reached
        self.best_step = 0

    def step(self, scene: Scene, hand: Hand, ph: Phase, goal: Goal, pos: np.ndarray) -> Step:
        info = scene.objects[goal.subject]
        c, _ = scene.pose(goal.subject)
        aim, _ = target_center(scene, goal.target, goal.region, goal.pred)
        d = aim[:2] - c[:2]
        dist = float(np.linalg.norm(d))
        u = d / max(dist, 1e-9)
        yaw = wrap_half_pi(math.atan2(u[1], u[0]) + math.pi / 2 - hand.axis0)  # fingers side by side across u
        reach = info["radius"]
        z_push = c[2] + 0.002
        z_safe = c[2] - info["bottom"] + info["top"] + 0.06
        behind = np.array([*(c[:2] - (reach + 0.03) * u), z_push])
        # a fixture behind it: the fingers set up inside its rim on the target's side instead, and
        # press the rim's inside outwards
        inside = obstructed(scene, goal.subject, behind, z_push) is not None
        if inside:
            z_push = c[2] + info["top"] - 0.008
            behind = np.array([*(c[:2] + (reach - 0.03) * u), z_push])
        ph.steps += 1
        if ph.name == "approach":
            hand.speed = 1.0
            above = np.array([behind[0], behind[1], max(z_safe, min(pos[2], z_safe + 0.1))])
            if np.linalg.norm(above[:2] - pos[:2]) < 0.01 or ph.steps > 60:
                ph.enter("push_down")
            return above, yaw, CLOSE
        if ph.name == "push_down":
            hand.speed = 0.6
            if abs(pos[2] - z_push) < 0.006 or ph.steps > 30:
                ph.enter("push")
            return behind, yaw, CLOSE
        if ph.name == "push":
            # the hand's offset across the pushing line; too far off and the object would turn away
            rel = pos[:2] - c[:2]
            across = abs(rel[0] * u[1] - rel[1] * u[0])
            if dist < 0.015 or ph.steps > 150:
                ph.enter("retreat")
                return pos, yaw, CLOSE
            if ph.steps == 1 or dist < self.best - 0.003:
                self.best, self.best_step = dist, ph.steps
            stuck = ph.steps - self.best_step > 25
            overrun = rel @ u > reach + 0.01 if inside else rel @ u > -reach + 0.01  # past the contact
            if across > 0.03 or overrun or stuck:
                ph.enter("approach")
                return pos + np.array([0.0, 0.0, 0.04]), yaw, CLOSE
            hand.speed = 0.25 if dist < 0.05 else 0.5
            contact = (reach - 0.005) if inside else -(reach + 0.005)
            ahead = c[:2] + contact * u + min(dist, 0.04) * u
            return np.array([ahead[0], ahead[1], z_push]), yaw, CLOSE
        if ph.name == "retreat":
            hand.speed = 1.0
            if ph.steps >= 10:
                ph.next_goal()
            return np.array([pos[0], pos[1], z_safe]) - np.array([*(0.02 * u), 0.0]), yaw, OPEN
        raise AssertionError(f"unknown phase {ph.name}")
