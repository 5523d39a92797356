"""Joint goals on the table's fixtures (and the kitchen's drawers and knobs): drawers are taken by
the handle from the front and pulled/pushed along the slide, a low drawer is pushed shut with the
closed hand, knobs are taken by their bar from above and turned with the wrist, doors on a
vertical hinge are pushed shut (:mod:`.doors`); a low drawer under another one is pushed shut by
the closed hand held level (:data:`LEVEL_SHUT`)."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gdbench.geometry import rot_z, wrap_half_pi
from gdbench.geometry import rotation_angle as angle_of
from gdbench.policies.expert.doors import DoorClose, is_door
from gdbench.policies.expert.motion import CLOSE, JOINT_SKILLS, OPEN, Goal, Hand, Scene, Step
from gdbench.policies.expert.phases import Ladder, Phase, Progress, SkillStep, held
from gdbench.policies.expert.regions import part_below_another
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


class ShutStep(SkillStep):
    """Pushing a low drawer shut: the closed hand pointing down in front of the handle bar."""

    def __init__(self, scene: Scene, hand: Hand, ph: Progress, goal: Goal, pos: np.ndarray, handle: np.ndarray,
                 u: np.ndarray, opened: float) -> None:
        super().__init__(scene, hand, ph, goal, pos)
        self.handle = handle
        self.u = u = u / np.linalg.norm(u)
        self.opened = opened
        yaw = wrap_half_pi(math.atan2(u[0], -u[1]) - hand.axis0)  # fingers side by side along the bar
        self.r_des = rot_z(yaw) @ hand.r0
        self.front = handle + 0.06 * u

    @functools.cached_property
    def above(self) -> np.ndarray:
        return np.array([self.front[0], self.front[1], max(self.handle[2] + 0.12, self.pos[2])])

    @property
    def level(self) -> np.ndarray:
        return np.array([self.front[0], self.front[1], self.handle[2] + 0.002])

    def through(self) -> np.ndarray:
        goal = self.handle - 0.05 * self.u
        goal[2] = self.handle[2] + 0.002
        return goal


SHUT: Ladder[ShutStep] = Ladder(
    Phase("approach", lambda c: (c.above, c.r_des, CLOSE), speed=1.0,
          exit=lambda c: np.linalg.norm(c.above[:2] - c.pos[:2]) < 0.015, timeout=80, then="reach"),
    Phase("reach", lambda c: (c.level, c.r_des, CLOSE), speed=0.6,
          exit=lambda c: abs(c.pos[2] - c.level[2]) < 0.008, timeout=60, then="move"),
    Phase("move", lambda c: (c.through(), c.r_des, CLOSE), speed=0.5,
          exit=lambda c: c.opened <= JOINT_SKILLS["Close"][1], timeout=120, then="retreat_joint"),
    Phase("retreat_joint", lambda c: (c.pos + 0.03 * c.u + np.array([0, 0, 0.03]), c.r_des, CLOSE), exit=held(10)),
)


def push_shut(scene: Scene, hand: Hand, ph: Progress, goal: Goal, pos: np.ndarray, handle: np.ndarray,
              u: np.ndarray, opened: float) -> Step:
    """Push a low drawer shut (too close to the table for the level handle grasp, whose fingers
    close vertically): the closed hand points down in front of the handle bar and pushes it along
    the slide until the drawer is shut (the bar must stand out further than anything above it)."""
    c = ShutStep(scene, hand, ph, goal, pos, handle, u, opened)
    ph.steps += 1
    return SHUT.step(ph, c)


LEVEL_TILT_DEG = 35.0  # the level push's hand points this far below the horizontal


class LevelShutStep(SkillStep):
    """Pushing a low drawer shut under another part: the closed hand pointing into the fixture and
    :data:`LEVEL_TILT_DEG` down, its fingers side by side along the bar, so that the fingertips reach
    the bar above the table while the hand rises away from the drawer above and the arm stays clear of
    the carcass (pushed from above, the hand meets the upper drawer's handle and the forearm the
    carcass: the official LIBERO-10 bottom drawer stalled 6 cm short of shut)."""

    def __init__(self, scene: Scene, hand: Hand, ph: Progress, goal: Goal, pos: np.ndarray, rot: np.ndarray,
                 handle: np.ndarray, u: np.ndarray, opened: float) -> None:
        super().__init__(scene, hand, ph, goal, pos)
        self.rot, self.handle, self.opened = rot, handle, opened
        self.u = u = u / np.linalg.norm(u)
        up = np.array([0.0, 0.0, 1.0])
        tilt = math.radians(LEVEL_TILT_DEG)
        z_h = -u * math.cos(tilt) - up * math.sin(tilt)  # pointing into the fixture, and down
        x_h = np.cross(up, -u)  # the fingers' travel: level, along the bar
        x_h /= np.linalg.norm(x_h)
        self.r_des = np.column_stack([x_h, np.cross(z_h, x_h), z_h])
        self.pre = handle - 0.10 * z_h
        self.front = handle + 0.015 * u  # the closed fingertips against the bar

    @property
    def turning(self) -> bool:
        return big_turn(self)


def big_turn(c: LevelShutStep | JointStep) -> bool:
    """A big turn of the wrist to make first, in a skill's first 45 steps (see the pick's approach)."""
    return bool(c.steps <= 45 and angle_of(c.r_des @ c.rot.T) > 0.6)


def turn_then_go(c: LevelShutStep | JointStep, grip: float) -> Step:
    """A handle skill's approach: a big turn first (back at home, where the wrist turns freely, then
    turned in place), then to the waiting point in front of the handle (``pre``)."""
    if c.turning:
        return (c.hand.toward_home(c.pos), c.rot, grip) if c.hand.far_from_home(c.pos) else (c.pos, c.r_des, grip)
    return c.pre, c.r_des, grip


LEVEL_SHUT: Ladder[LevelShutStep] = Ladder(
    Phase("approach", lambda c: turn_then_go(c, CLOSE), speed=1.0, timeout=80, then="reach",
          exit=lambda c: not c.turning and np.linalg.norm(c.pre - c.pos) < 0.02),
    Phase("reach", lambda c: (c.front, c.r_des, CLOSE), speed=0.6,
          exit=lambda c: np.linalg.norm(c.front - c.pos) < 0.01, timeout=30, then="move"),
    Phase("move", lambda c: (c.handle - 0.05 * c.u, c.r_des, CLOSE), speed=0.5,
          exit=lambda c: c.opened <= JOINT_SKILLS["Close"][1], timeout=120, then="retreat_joint"),
    Phase("retreat_joint", lambda c: (c.pos + 0.06 * c.u, c.r_des, CLOSE), exit=held(10)),
)


class JointStep(SkillStep):
    """A drawer's or a knob's handle at one step, the hand's orientation for it, and where it
    waits before reaching (``pre``)."""

    def __init__(self, skill: TableJoints, scene: Scene, hand: Hand, ph: Progress, goal: Goal, pos: np.ndarray,
                 rot: np.ndarray) -> None:
        super().__init__(scene, hand, ph, goal, pos)
        self.skill = skill
        self.rot = rot
        fixture, part = goal.subject, goal.region
        self.spec = spec = scene.objects[fixture]["parts"][part]
        ppos, self.prot, q = scene.part(fixture, part)
        x = openness(spec, q)
        self.sign, stop = JOINT_SKILLS[goal.pred]
        self.handle = ppos + self.prot @ np.asarray(spec["handle"])
        self.done = x >= stop if self.sign > 0 else x <= stop
        self.slide = spec["joint"] == "slide"
        fixture_rot = scene.rot(fixture)
        if self.slide:
            self.u = u = fixture_rot @ np.asarray(spec["axis"])  # the direction the part opens
            # hand pointing into the fixture (-u), fingers closing vertically across the bar
            z_h = -u / np.linalg.norm(u)
            x_h = np.array([0.0, 0.0, 1.0])
            self.r_des = np.column_stack([x_h, np.cross(z_h, x_h), z_h])
            self.pre = self.handle + 0.10 * u
        else:
            self.axis = fixture_rot @ np.asarray(spec["axis"])
            bar = self.prot[:, spec["handle_axis"]]
            closing = math.atan2(bar[1], bar[0]) + math.pi / 2  # fingers close across the bar
            if ph.name in ("approach", "reach", "grip"):
                skill.knob_yaw = wrap_half_pi(closing - hand.axis0)
            self.r_des = rot_z(skill.knob_yaw) @ hand.r0
            self.pre = self.handle + np.array([0.0, 0.0, 0.08])

    @property
    def turning(self) -> bool:
        """A big turn of the wrist first (never once the goal is met)."""
        return not self.done and big_turn(self)

    @property
    def retreat_steps(self) -> int:
        return 16 if self.slide else 10


def _at_handle(c: JointStep) -> bool:
    err = c.handle - c.pos
    if c.slide:  # an offset along the bar does not matter for the grasp
        bar = c.prot[:, c.spec["handle_axis"]]
        err = err - (err @ bar) * bar * (abs(err @ bar) < 0.025)
    return bool(np.linalg.norm(err) < 0.006)


def _joint_move(c: JointStep) -> Step:
    if c.slide:
        return c.handle + c.sign * 0.04 * c.u, c.r_des, CLOSE
    c.skill.knob_yaw += c.sign * 0.08 * (1 if c.axis[2] > 0 else -1)
    return c.handle, rot_z(c.skill.knob_yaw) @ c.hand.r0, CLOSE


def _joint_retreat(c: JointStep) -> Step:
    """Back off the handle, then (drawers) rise above the drawer front so that the next motion
    cannot catch it (not on the step that ends the goal)."""
    if not c.slide:
        return c.handle + np.array([0.0, 0.0, 0.06]), c.rot, OPEN
    rise = 0.1 if 5 < c.steps < c.retreat_steps else 0.0
    return c.handle + (0.07 * c.u + rise * np.array([0.0, 0.0, 1.0])), c.rot, OPEN


JOINT: Ladder[JointStep] = Ladder(
    Phase("approach", lambda c: turn_then_go(c, OPEN), speed=1.0, timeout=80, then="reach",
          exit=lambda c: "retreat_joint" if c.done else not c.turning and np.linalg.norm(c.pre - c.pos) < 0.02),
    Phase("reach", lambda c: (c.handle, c.r_des, OPEN), speed=0.6, exit=_at_handle, timeout=40, then="grip"),
    Phase("grip", lambda c: (c.handle, c.r_des, CLOSE), exit=held(8), then="move"),
    Phase("move", _joint_move, speed=0.5, exit=lambda c: c.done, timeout=120, then="release_joint"),
    Phase("release_joint", lambda c: (c.pos, c.rot, OPEN), exit=held(4), then="retreat_joint"),
    Phase("retreat_joint", _joint_retreat, exit=lambda c: c.steps >= c.retreat_steps),
)


@dataclass
class TableJoints:
    """Drawers (grasped, or pushed shut when low), knobs and closing doors; serves every joint goal it
    is given (the table's skill set, and the kitchen's after its own). One lives for one goal."""

    knob_yaw: float = 0.0  # the hand's yaw on a knob's bar, turned with the knob
    door: DoorClose = field(default_factory=DoorClose)

    def step(self, scene: Scene, hand: Hand, ph: Progress, goal: Goal, pos: np.ndarray, rot: np.ndarray) -> Step:
        fixture, part = goal.subject, goal.region
        spec = scene.objects[fixture]["parts"][part]
        ppos, prot, q = scene.part(fixture, part)
        if is_door(spec):
            return self.door.step(scene, hand, ph, goal, pos, openness(spec, q))
        handle = ppos + prot @ np.asarray(spec["handle"])
        bottom = float(scene.priv[fixture][2]) + scene.objects[fixture]["bottom"]
        if spec["joint"] == "slide" and goal.pred == "Close" and handle[2] - bottom < 0.10:
            u = scene.rot(fixture) @ np.asarray(spec["axis"])
            if part_below_another(scene.objects, fixture, part):  # a drawer above: pushed level, from the front
                ph.steps += 1
                return LEVEL_SHUT.step(ph, LevelShutStep(scene, hand, ph, goal, pos, rot, handle, u, openness(spec, q)))
            return push_shut(scene, hand, ph, goal, pos, handle, u, openness(spec, q))
        c = JointStep(self, scene, hand, ph, goal, pos, rot)
        ph.steps += 1
        return JOINT.step(ph, c)
