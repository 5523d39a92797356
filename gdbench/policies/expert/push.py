"""Pushing an object without a grasp (a plate) along the table onto its target region."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from gdbench.geometry import wrap_half_pi
from gdbench.policies.expert.motion import CLOSE, OPEN, Goal, Hand, Scene, Step
from gdbench.policies.expert.phases import Ladder, Phase, Progress, SkillStep, held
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


class PushStep(SkillStep):
    """The push's geometry at one step: the line from the object to the target, where the fingers
    set up (``behind``: behind it, or inside its rim when a fixture stands behind it)."""

    def __init__(self, skill: Push, scene: Scene, hand: Hand, ph: Progress, goal: Goal, pos: np.ndarray) -> None:
        super().__init__(scene, hand, ph, goal, pos)
        self.skill = skill
        info = scene.objects[goal.subject]
        self.c, _ = scene.pose(goal.subject)
        aim, _ = target_center(scene, goal.target, goal.region, goal.pred)
        d = aim[:2] - self.c[:2]
        self.dist = float(np.linalg.norm(d))
        self.u = u = d / max(self.dist, 1e-9)
        self.yaw = wrap_half_pi(math.atan2(u[1], u[0]) + math.pi / 2 - hand.axis0)  # fingers side by side across u
        self.reach = reach = info["radius"]
        self.z_push = self.c[2] + 0.002
        self.z_safe = self.c[2] - info["bottom"] + info["top"] + 0.06
        self.behind = np.array([*(self.c[:2] - (reach + 0.03) * u), self.z_push])
        # a fixture behind it: the fingers set up inside its rim on the target's side instead, and
        # press the rim's inside outwards
        self.inside = obstructed(scene, goal.subject, self.behind, self.z_push) is not None
        if self.inside:
            self.z_push = self.c[2] + info["top"] - 0.008
            self.behind = np.array([*(self.c[:2] + (reach - 0.03) * u), self.z_push])

    @functools.cached_property
    def above(self) -> np.ndarray:
        """Over the set-up point, at a safe height (and no higher than 10 cm above it)."""
        return np.array([self.behind[0], self.behind[1], max(self.z_safe, min(self.pos[2], self.z_safe + 0.1))])

    @property
    def arrived(self) -> bool:
        """On the target (or out of time: the timeout wins over setting up again)."""
        return self.dist < 0.015 or self.steps > PUSH_TIMEOUT

    @functools.cached_property
    def off_line(self) -> bool:
        """The hand is off the pushing line (the object would turn away), past the contact, or the
        object stopped getting closer: set up again. Read after :func:`_drive` kept the best distance."""
        rel = self.pos[:2] - self.c[:2]
        across = abs(rel[0] * self.u[1] - rel[1] * self.u[0])
        stuck = self.steps - self.skill.best_step > 25
        overrun = rel @ self.u > (self.reach + 0.01 if self.inside else -self.reach + 0.01)  # past the contact
        return bool(across > 0.03 or overrun or stuck)


def _drive(c: PushStep) -> Step:
    """The hand a little ahead of the contact on the line; it holds still (the push is over) or
    lifts (to set up again) on the step the phase ends."""
    if c.arrived:
        return c.pos, c.yaw, CLOSE
    skill = c.skill
    if c.steps == 1 or c.dist < skill.best - 0.003:
        skill.best, skill.best_step = c.dist, c.steps
    if c.off_line:
        return c.pos + np.array([0.0, 0.0, 0.04]), c.yaw, CLOSE
    c.hand.speed = 0.25 if c.dist < 0.05 else 0.5  # (not on the steps the phase ends)
    contact = (c.reach - 0.005) if c.inside else -(c.reach + 0.005)
    ahead = c.c[:2] + contact * c.u + min(c.dist, 0.04) * c.u
    return np.array([ahead[0], ahead[1], c.z_push]), c.yaw, CLOSE


PUSH_TIMEOUT = 150  # steps of one drive
PUSH: Ladder[PushStep] = Ladder(
    Phase("approach", lambda c: (c.above, c.yaw, CLOSE), speed=1.0,
          exit=lambda c: np.linalg.norm(c.above[:2] - c.pos[:2]) < 0.01, timeout=60, then="push_down"),
    Phase("push_down", lambda c: (c.behind, c.yaw, CLOSE), speed=0.6,
          exit=lambda c: abs(c.pos[2] - c.z_push) < 0.006, timeout=30, then="push"),
    Phase("push", _drive, timeout=PUSH_TIMEOUT, then="retreat",
          exit=lambda c: True if c.arrived else "approach" if c.off_line else False),
    Phase("retreat", lambda c: (np.array([c.pos[0], c.pos[1], c.z_safe]) - np.array([*(0.02 * c.u), 0.0]), c.yaw, OPEN),
          speed=1.0, exit=held(10)),
)


@dataclass
class Push:
    """The closed fingers go down behind the object, on the line from the target through its centre,
    and drive it there, re-aiming as it goes; when it drifts off the line (or stops getting closer)
    the hand lifts and sets up again.

    Where a fixture stands behind the object (a plate before a cabinet, the gap narrower than the
    hand), the fingers go down inside its rim instead, just below the rim's top on the side facing
    the target, and drive it by pressing that side of the rim outwards; once the object has moved
    clear, the next set-up is behind it again. One lives for one goal."""

    best: float = 0.0  # the smallest distance to the goal in this drive, and the step it was reached
    best_step: int = 0

    def step(self, scene: Scene, hand: Hand, ph: Progress, goal: Goal, pos: np.ndarray) -> Step:
        c = PushStep(self, scene, hand, ph, goal, pos)
        ph.steps += 1
        return PUSH.step(ph, c)
