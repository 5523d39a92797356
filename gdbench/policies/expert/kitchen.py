"""Kitchen joint skills (RoboCasa-style fixtures): push buttons, the faucet's lever and spout, and
opening hinged doors (:class:`~gdbench.policies.expert.doors.DoorOpen`). Each is a closed loop on
the privileged state and moves the hand only: the joints move because the hand pushes or pulls them.

* push buttons (a microwave's start/stop, a coffee machine's button): the closed fingers come in
  front of (or above) the button and press it along its axis until the appliance's latched
  ``power`` part shows the wanted state;
* a lever on a horizontal hinge (the faucet handle): pinched from above across its width and
  carried up (on) or down (off) along its arc;
* a spout on a vertical hinge: the closed fingers push the arm's side along its arc.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from gdbench.geometry import rot_z, wrap_half_pi
from gdbench.geometry import rotation_angle as angle_of
from gdbench.policies.expert.articulated import joint_done
from gdbench.policies.expert.doors import DoorOpen, is_door
from gdbench.policies.expert.motion import CLOSE, OPEN, Goal, Hand, Scene, Step, rot_axis, rotate
from gdbench.policies.expert.phases import Ladder, Phase, Progress, SkillStep, held


@dataclass
class KitchenJoints:
    """The kitchen's own joint skills; :meth:`step` returns None where the table's serve (drawers,
    stove knobs, closing doors). One lives for one goal."""

    door_open: DoorOpen = field(default_factory=DoorOpen)

    def step(self, scene: Scene, hand: Hand, ph: Progress, goal: Goal, pos: np.ndarray, rot: np.ndarray
             ) -> Step | None:
        pred, fixture, part = goal.pred, goal.subject, goal.region
        parts = scene.objects[fixture]["parts"]
        spec = parts[part]
        want = spec["opened"] if pred in ("Open", "TurnOn") else spec["closed"]
        buttons = [n for n, p in parts.items()
                   if p["sets"] is not None and p["sets"][0] == part and abs(p["sets"][1] - want) < 1e-9]
        if buttons:
            return press(scene, hand, ph, goal, pos, rot, buttons[0])
        if spec["joint"] != "hinge":
            return None
        axis = scene.rot(fixture) @ np.asarray(spec["axis"], dtype=np.float64)
        if abs(axis[2]) < 0.5:
            return lever(scene, hand, ph, goal, pos)
        if is_door(spec) and pred in ("TurnOn", "TurnOff"):
            return spout(scene, hand, ph, goal, pos)
        if is_door(spec) and pred == "Open":
            _, _, q = scene.part(fixture, part)
            return self.door_open.step(scene, hand, ph, goal, pos, joint_done(spec, "Open", q, 0.03))
        return None


class PressStep(SkillStep):
    """Pressing a button along its axis ``u`` (``down``: from above) with the hand ``r_des``; it is
    ``done`` when the latched power part shows the goal's state; ``pre``: where the press starts."""

    def __init__(self, scene: Scene, hand: Hand, ph: Progress, goal: Goal, pos: np.ndarray, rot: np.ndarray,
                 button: str) -> None:
        super().__init__(scene, hand, ph, goal, pos)
        fixture = goal.subject
        spec = scene.objects[fixture]["parts"][button]
        bpos, _, _ = scene.part(fixture, button)
        fr = scene.rot(fixture)
        u = fr @ np.asarray(spec["axis"], dtype=np.float64)
        u /= np.linalg.norm(u)
        self.down = u[2] < -0.7
        if self.down:
            self.r_des = hand.r0
        elif bpos[2] > hand.home[2] + 0.15:
            # high up and far in (a coffee machine's front above its spout arm), out of reach of a level
            # hand: from above, fingers side by side across the press, the hand pitched 35 degrees
            # towards it so that the fingertips lead (the hand's body stands 2 cm proud of the fingers)
            yaw = wrap_half_pi(math.atan2(u[1], u[0]) + math.pi / 2 - hand.axis0)
            self.r_des = rot_axis(np.array([-u[1], u[0], 0.0]), -math.radians(35.0)) @ rot_z(yaw) @ hand.r0
            fy = fr[:, 1]  # off the button's centre, away from the fixture's middle
            side = 1.0 if float((bpos - np.asarray(scene.priv[fixture][:3])) @ fy) >= 0 else -1.0
            bpos = bpos + 0.03 * side * fy
        else:
            # the hand level, pointing along the press, fingers closing vertically: narrow sideways
            # (a microwave's buttons are 8 cm from its door's handle bar, a cabinet may stand 3 cm
            # beyond them); rolled so that the wrist stays inside its range on that side of the arm
            lateral = float((bpos - hand.home) @ np.array([-u[1], u[0], 0.0]))
            x_h = np.array([0.0, 0.0, -1.0 if lateral >= 0 else 1.0])
            self.r_des = np.column_stack([x_h, np.cross(u, x_h), u])
        _, _, qt = scene.part(fixture, goal.region)
        self.done = joint_done(scene.objects[fixture]["parts"][goal.region], goal.pred, qt, 0.0)
        self.u, self.bpos, self.rot = u, bpos, rot
        self.pre = bpos - (0.08 if self.down else 0.07) * u

    @property
    def turning(self) -> bool:
        """The wrist turns first, where the hand is."""
        return bool(self.steps <= 40 and angle_of(self.r_des @ self.rot.T) > 0.3)


def _press_approach(c: PressStep) -> Step:
    if c.turning:
        return c.pos, c.r_des, CLOSE
    goal = c.pre.copy()
    if c.down and np.linalg.norm(c.pre[:2] - c.pos[:2]) > 0.03:
        goal[2] = max(c.pre[2] + 0.03, c.pos[2])  # over the appliance, never through it
    return goal, c.r_des, CLOSE


PRESS: Ladder[PressStep] = Ladder(
    Phase("approach", _press_approach, speed=1.0, timeout=90, then="press",
          exit=lambda c: not c.turning and np.linalg.norm(c.pre - c.pos) < 0.012),
    Phase("press", lambda c: (c.bpos + 0.015 * c.u, c.r_des, CLOSE), speed=0.3, exit=lambda c: c.done, timeout=80,
          then="release_press"),
    Phase("release_press", lambda c: (c.pre - 0.02 * c.u, c.r_des, CLOSE), speed=0.6, exit=held(12)),
)


def press(scene: Scene, hand: Hand, ph: Progress, goal: Goal, pos: np.ndarray, rot: np.ndarray, button: str
          ) -> Step:
    """Press ``button`` with the closed fingers along its axis until the goal's part (the latched
    power part) is in the goal's state; then back off along the axis."""
    c = PressStep(scene, hand, ph, goal, pos, rot, button)
    ph.steps += 1
    return PRESS.step(ph, c)


class ArcStep(SkillStep):
    """Pushing ``contact`` (a point of a part, world) round ``axis`` through ``hinge`` in the
    direction ``sign`` with the closed fingers (:func:`arc_push`)."""

    def __init__(self, scene: Scene, hand: Hand, ph: Progress, goal: Goal, pos: np.ndarray, hinge: np.ndarray,
                 axis: np.ndarray, contact: np.ndarray, sign: float, done: bool, r_des: np.ndarray, *,
                 surface: float, lead: float, stand_off: float, above: float, push_speed: float) -> None:
        super().__init__(scene, hand, ph, goal, pos)
        self.hinge, self.axis, self.sign, self.done, self.r_des = hinge, axis, sign, done, r_des
        self.surface, self.lead, self.above, self.push_speed = surface, lead, above, push_speed
        self.rel = contact - hinge
        t = sign * np.cross(axis, self.rel)
        self.t = t / max(np.linalg.norm(t), 1e-9)
        self.pre = contact - (stand_off + surface) * self.t

    @functools.cached_property
    def over(self) -> np.ndarray:
        """Above the start of the push (at the current height while still far from it)."""
        goal = self.pre + np.array([0.0, 0.0, self.above])
        if np.linalg.norm(goal[:2] - self.pos[:2]) > 0.03:
            goal[2] = max(goal[2], self.pos[2])
        return goal

    def ahead(self) -> Step:
        """On the arc a little (``lead``) ahead of the part."""
        self.hand.speed = self.push_speed
        ahead = self.hinge + rotate(self.rel, self.axis, self.sign * self.lead)
        return ahead - self.surface * self.t, self.r_des, CLOSE


ARC: Ladder[ArcStep] = Ladder(
    Phase("approach", lambda c: (c.over, c.r_des, CLOSE), speed=1.0, timeout=100, then="down",
          exit=lambda c: "back_off" if c.done else np.linalg.norm(c.over - c.pos) < 0.015),
    Phase("down", lambda c: (c.pre, c.r_des, CLOSE), speed=0.6, exit=lambda c: np.linalg.norm(c.pre - c.pos) < 0.01,
          timeout=50, then="push"),
    Phase("push", ArcStep.ahead, exit=lambda c: c.done, timeout=160, then="back_off"),  # at the skill's push_speed
    Phase("back_off", lambda c: (c.pos - 0.03 * c.t + np.array([0.0, 0.0, 0.03]), c.r_des, CLOSE), speed=0.6,
          exit=held(12)),
)


def arc_push(scene: Scene, hand: Hand, ph: Progress, goal: Goal, pos: np.ndarray, hinge: np.ndarray,
             axis: np.ndarray, contact: np.ndarray, sign: float, done: bool, r_des: np.ndarray, surface: float,
             lead: float = 0.3, stand_off: float = 0.05, above: float = 0.06, push_speed: float = 0.4) -> Step:
    """Push ``contact`` round ``axis`` through ``hinge`` in the direction ``sign``, with the closed
    fingers: from above a point ``stand_off`` behind the contact, down to it, then keep the hand on
    the arc a little ahead of the part (``lead`` rad; ``surface``: the distance from the grip site to
    the fingers' pushing face) until ``done``; back off and up."""
    c = ArcStep(scene, hand, ph, goal, pos, hinge, axis, contact, sign, done, r_des, surface=surface, lead=lead,
                stand_off=stand_off, above=above, push_speed=push_speed)
    ph.steps += 1
    return ARC.step(ph, c)


class LeverStep(SkillStep):
    """A lever on a horizontal hinge pinched near its tip (``grip_pt``) and carried along its arc."""

    def __init__(self, scene: Scene, hand: Hand, ph: Progress, goal: Goal, pos: np.ndarray) -> None:
        super().__init__(scene, hand, ph, goal, pos)
        fixture, part = goal.subject, goal.region
        spec = scene.objects[fixture]["parts"][part]
        self.hinge, self.prot, q = scene.part(fixture, part)
        axis = scene.rot(fixture) @ np.asarray(spec["axis"], dtype=np.float64)
        self.axis = axis / np.linalg.norm(axis)
        self.sign = 1.0 if goal.pred == "TurnOn" else -1.0
        self.done = joint_done(spec, goal.pred, q, 0.25 if self.sign > 0 else 0.2)
        # near the tip: a lever standing up leans towards the hand, whose palm must clear it
        self.rel = self.prot @ np.asarray(spec["handle"], dtype=np.float64)
        self.grip_pt = self.hinge + self.rel
        self.r_des = rot_z(wrap_half_pi(math.atan2(self.axis[1], self.axis[0]) - hand.axis0)) @ hand.r0
        self.above = self.grip_pt + np.array([0.0, 0.0, 0.05])


LEVER: Ladder[LeverStep] = Ladder(
    Phase("approach", lambda c: (c.above, c.r_des, OPEN), speed=1.0, timeout=100, then="reach",
          exit=lambda c: "retreat_lever" if c.done else np.linalg.norm(c.above - c.pos) < 0.015),
    Phase("reach", lambda c: (c.grip_pt, c.r_des, OPEN), speed=0.5,
          exit=lambda c: np.linalg.norm(c.grip_pt - c.pos) < 0.006, timeout=50, then="grip"),
    Phase("grip", lambda c: (c.grip_pt, c.r_des, CLOSE), exit=held(8), then="move"),
    Phase("move", lambda c: (c.hinge + rotate(c.rel, c.axis, c.sign * 0.3), c.r_des, CLOSE), speed=0.4,
          exit=lambda c: c.done, timeout=120, then="release_lever"),
    Phase("release_lever", lambda c: (c.pos, c.r_des, OPEN), exit=held(6), then="retreat_lever"),
    Phase("retreat_lever", lambda c: (c.pos + np.array([-0.02, 0.0, 0.06]), c.r_des, OPEN), exit=held(10)),
)


def lever(scene: Scene, hand: Hand, ph: Progress, goal: Goal, pos: np.ndarray) -> Step:
    """A lever on a horizontal hinge (the faucet): pinched from above across its width near the
    tip (the fingers close along the hinge axis, so the lever pivots between the pads), then
    carried along its arc, up for on; pressed down near the tip by the closed fingers for off."""
    c = LeverStep(scene, hand, ph, goal, pos)
    if c.sign < 0:
        # off: the lever stands up towards the robot, its tip at the edge of the arm's reach: pressed
        # down near the tip by the closed fingers (closing along the lever, narrow across it)
        along = math.atan2(c.rel[1], c.rel[0])
        r_push = rot_z(wrap_half_pi(along - hand.axis0)) @ hand.r0
        contact = c.grip_pt + c.prot @ np.array([0.0, 0.0, 0.009])
        return arc_push(scene, hand, ph, goal, pos, c.hinge, c.axis, contact, -1.0, c.done, r_push, surface=0.014,
                        lead=0.35, stand_off=0.0, above=0.04, push_speed=1.0)
    ph.steps += 1
    return LEVER.step(ph, c)


def spout(scene: Scene, hand: Hand, ph: Progress, goal: Goal, pos: np.ndarray) -> Step:
    """A spout on a vertical hinge: the closed fingers push the arm's side round."""
    fixture, part = goal.subject, goal.region
    spec = scene.objects[fixture]["parts"][part]
    hinge, prot, q = scene.part(fixture, part)
    axis = scene.rot(fixture) @ np.asarray(spec["axis"], dtype=np.float64)
    axis /= np.linalg.norm(axis)
    # on: into the on range from below its start (turned the positive way), off: back
    rng = spec["on_range"]
    sign = 1.0 if (goal.pred == "TurnOn") == (q < rng[0]) else -1.0
    done = joint_done(spec, goal.pred, q, 0.25)
    arm = prot @ np.asarray(spec["handle"], dtype=np.float64)
    contact = hinge + 0.85 * arm
    along = math.atan2(arm[1], arm[0])
    r_des = rot_z(wrap_half_pi(along - hand.axis0)) @ hand.r0
    return arc_push(scene, hand, ph, goal, pos, hinge, axis, contact, sign, done, r_des, surface=0.012 + 0.015,
                    lead=0.3, stand_off=0.03, above=0.05)
