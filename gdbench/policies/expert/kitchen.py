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

import math

import numpy as np

from gdbench.geometry import rot_z, wrap_half_pi
from gdbench.geometry import rotation_angle as angle_of
from gdbench.policies.expert.articulated import joint_done
from gdbench.policies.expert.doors import DoorOpen, is_door
from gdbench.policies.expert.motion import CLOSE, OPEN, Goal, Hand, Phase, Scene, Step, rot_axis, rotate


class KitchenJoints:
    """The kitchen's own joint skills; :meth:`step` returns None where the table's serve (drawers,
    stove knobs, closing doors)."""

    def __init__(self) -> None:
        self.door_open = DoorOpen()

    def step(self, scene: Scene, hand: Hand, ph: Phase, goal: Goal, pos: np.ndarray, rot: np.ndarray
             ) -> Step | None:
        pred, fixture, part = goal.pred, goal.subject, goal.region
        parts = scene.objects[fixture]["parts"]
        spec = parts[part]
        want = spec["opened"] if pred in ("Open", "TurnOn") else spec["closed"]
        buttons = [n for n, p in parts.items()
                   if p["sets"] is not None and p["sets"][0] == part and abs(p["sets"][1] - want) < 1e-9]
        if buttons:
            return press(scene, hand, ph, pos, rot, fixture, buttons[0], part, pred)
        if spec["joint"] != "hinge":
            return None
        axis = scene.rot(fixture) @ np.asarray(spec["axis"], dtype=np.float64)
        if abs(axis[2]) < 0.5:
            return lever(scene, hand, ph, pos, fixture, part, pred)
        if is_door(spec) and pred in ("TurnOn", "TurnOff"):
            return spout(scene, hand, ph, pos, fixture, part, pred)
        if is_door(spec) and pred == "Open":
            _, _, q = scene.part(fixture, part)
            return self.door_open.step(scene, hand, ph, goal, pos, joint_done(spec, "Open", q, 0.03))
        return None


def press(scene: Scene, hand: Hand, ph: Phase, pos: np.ndarray, rot: np.ndarray, fixture: str, button: str,
          target: str, pred: str) -> Step:
    """Press ``button`` with the closed fingers along its axis until ``target`` (the latched
    power part) is in the goal's state; then back off along the axis."""
    spec = scene.objects[fixture]["parts"][button]
    bpos, _, _ = scene.part(fixture, button)
    fr = scene.rot(fixture)
    u = fr @ np.asarray(spec["axis"], dtype=np.float64)
    u /= np.linalg.norm(u)
    down = u[2] < -0.7
    if down:
        r_des = hand.r0
    elif bpos[2] > hand.home[2] + 0.15:
        # high up and far in (a coffee machine's front above its spout arm), out of reach of a level
        # hand: from above, fingers side by side across the press, the hand pitched 35 degrees
        # towards it so that the fingertips lead (the hand's body stands 2 cm proud of the fingers)
        yaw = wrap_half_pi(math.atan2(u[1], u[0]) + math.pi / 2 - hand.axis0)
        r_des = rot_axis(np.array([-u[1], u[0], 0.0]), -math.radians(35.0)) @ rot_z(yaw) @ hand.r0
        fy = fr[:, 1]  # off the button's centre, away from the fixture's middle
        side = 1.0 if float((bpos - np.asarray(scene.priv[fixture][:3])) @ fy) >= 0 else -1.0
        bpos = bpos + 0.03 * side * fy
    else:
        # the hand level, pointing along the press, fingers closing vertically: narrow sideways
        # (a microwave's buttons are 8 cm from its door's handle bar, a cabinet may stand 3 cm
        # beyond them); rolled so that the wrist stays inside its range on that side of the arm
        lateral = float((bpos - hand.home) @ np.array([-u[1], u[0], 0.0]))
        x_h = np.array([0.0, 0.0, -1.0 if lateral >= 0 else 1.0])
        r_des = np.column_stack([x_h, np.cross(u, x_h), u])
    _, _, qt = scene.part(fixture, target)
    done = joint_done(scene.objects[fixture]["parts"][target], pred, qt, 0.0)
    pre = bpos - (0.08 if down else 0.07) * u
    ph.steps += 1
    if ph.name == "approach":
        hand.speed = 1.0
        if ph.steps <= 40 and angle_of(r_des @ rot.T) > 0.3:
            return pos, r_des, CLOSE  # turn the wrist first, where the hand is
        goal = pre.copy()
        if down and np.linalg.norm(pre[:2] - pos[:2]) > 0.03:
            goal[2] = max(pre[2] + 0.03, pos[2])  # over the appliance, never through it
        if np.linalg.norm(pre - pos) < 0.012 or ph.steps > 90:
            ph.enter("press")
        return goal, r_des, CLOSE
    if ph.name == "press":
        hand.speed = 0.3
        if done or ph.steps > 80:
            ph.enter("release_press")
        return bpos + 0.015 * u, r_des, CLOSE
    if ph.name == "release_press":
        hand.speed = 0.6
        if ph.steps >= 12:
            ph.next_goal()
        return pre - 0.02 * u, r_des, CLOSE
    raise AssertionError(f"unknown phase {ph.name}")


def arc_push(hand: Hand, ph: Phase, pos: np.ndarray, hinge: np.ndarray, axis: np.ndarray, contact: np.ndarray,
             sign: float, done: bool, r_des: np.ndarray, surface: float, lead: float = 0.3, stand_off: float = 0.05,
             above: float = 0.06, max_push: int = 160, push_speed: float = 0.4) -> Step:
    """Push ``contact`` (a point of a part, world) round ``axis`` through ``hinge`` in the
    direction ``sign``, with the closed fingers: from above a point ``stand_off`` behind the
    contact, down to it, then keep the hand on the arc a little ahead of the part (``lead``
    rad; ``surface``: the distance from the grip site to the fingers' pushing face) until
    ``done``; back off and up."""
    rel = contact - hinge
    t = sign * np.cross(axis, rel)
    t /= max(np.linalg.norm(t), 1e-9)
    pre = contact - (stand_off + surface) * t
    ph.steps += 1
    if ph.name == "approach":
        hand.speed = 1.0
        goal = pre + np.array([0.0, 0.0, above])
        if np.linalg.norm(goal[:2] - pos[:2]) > 0.03:
            goal[2] = max(goal[2], pos[2])
        if done:
            ph.enter("back_off")
        elif np.linalg.norm(goal - pos) < 0.015 or ph.steps > 100:
            ph.enter("down")
        return goal, r_des, CLOSE
    if ph.name == "down":
        hand.speed = 0.6
        if np.linalg.norm(pre - pos) < 0.01 or ph.steps > 50:
            ph.enter("push")
        return pre, r_des, CLOSE
    if ph.name == "push":
        hand.speed = push_speed
        if done or ph.steps > max_push:
            ph.enter("back_off")
        ahead = hinge + rotate(rel, axis, sign * lead)
        return ahead - surface * t, r_des, CLOSE
    if ph.name == "back_off":
        hand.speed = 0.6
        if ph.steps >= 12:
            ph.next_goal()
        return pos - 0.03 * t + np.array([0.0, 0.0, 0.03]), r_des, CLOSE
    raise AssertionError(f"unknown phase {ph.name}")


def lever(scene: Scene, hand: Hand, ph: Phase, pos: np.ndarray, fixture: str, part: str, pred: str) -> Step:
    """A lever on a horizontal hinge (the faucet): pinched from above across its width near the
    tip (the fingers close along the hinge axis, so the lever pivots between the pads), then
    carried along its arc, up for on; pressed down near the tip by the closed fingers for off."""
    spec = scene.objects[fixture]["parts"][part]
    hinge, prot, q = scene.part(fixture, part)
    axis = scene.rot(fixture) @ np.asarray(spec["axis"], dtype=np.float64)
    axis /= np.linalg.norm(axis)
    sign = 1.0 if pred == "TurnOn" else -1.0
    done = joint_done(spec, pred, q, 0.25 if sign > 0 else 0.2)
    # near the tip: a lever standing up leans towards the hand, whose palm must clear it
    rel = prot @ np.asarray(spec["handle"], dtype=np.float64)
    grip_pt = hinge + rel
    if sign < 0:
        # off: the lever stands up towards the robot, its tip at the edge of the arm's reach: pressed
        # down near the tip by the closed fingers (closing along the lever, narrow across it)
        along = math.atan2(rel[1], rel[0])
        r_push = rot_z(wrap_half_pi(along - hand.axis0)) @ hand.r0
        contact = grip_pt + prot @ np.array([0.0, 0.0, 0.009])
        return arc_push(hand, ph, pos, hinge, axis, contact, -1.0, done, r_push, surface=0.014, lead=0.35,
                        stand_off=0.0, above=0.04, push_speed=1.0)
    r_des = rot_z(wrap_half_pi(math.atan2(axis[1], axis[0]) - hand.axis0)) @ hand.r0
    ph.steps += 1
    above = grip_pt + np.array([0.0, 0.0, 0.05])
    if ph.name == "approach":
        hand.speed = 1.0
        if done:
            ph.enter("retreat_lever")
        elif np.linalg.norm(above - pos) < 0.015 or ph.steps > 100:
            ph.enter("reach")
        return above, r_des, OPEN
    if ph.name == "reach":
        hand.speed = 0.5
        if np.linalg.norm(grip_pt - pos) < 0.006 or ph.steps > 50:
            ph.enter("grip")
        return grip_pt, r_des, OPEN
    if ph.name == "grip":
        if ph.steps >= 8:
            ph.enter("move")
        return grip_pt, r_des, CLOSE
    if ph.name == "move":
        hand.speed = 0.4
        if done or ph.steps > 120:
            ph.enter("release_lever")
        return hinge + rotate(rel, axis, sign * 0.3), r_des, CLOSE
    if ph.name == "release_lever":
        if ph.steps >= 6:
            ph.enter("retreat_lever")
        return pos, r_des, OPEN
    if ph.name == "retreat_lever":
        if ph.steps >= 10:
            ph.next_goal()
        return pos + np.array([-0.02, 0.0, 0.06]), r_des, OPEN
    raise AssertionError(f"unknown phase {ph.name}")


def spout(scene: Scene, hand: Hand, ph: Phase, pos: np.ndarray, fixture: str, part: str, pred: str) -> Step:
    """A spout on a vertical hinge: the closed fingers push the arm's side round."""
    spec = scene.objects[fixture]["parts"][part]
    hinge, prot, q = scene.part(fixture, part)
    axis = scene.rot(fixture) @ np.asarray(spec["axis"], dtype=np.float64)
    axis /= np.linalg.norm(axis)
    # on: into the on range from below its start (turned the positive way), off: back
    rng = spec["on_range"]
    sign = 1.0 if (pred == "TurnOn") == (q < rng[0]) else -1.0
    done = joint_done(spec, pred, q, 0.25)
    arm = prot @ np.asarray(spec["handle"], dtype=np.float64)
    contact = hinge + 0.85 * arm
    along = math.atan2(arm[1], arm[0])
    r_des = rot_z(wrap_half_pi(along - hand.axis0)) @ hand.r0
    return arc_push(hand, ph, pos, hinge, axis, contact, sign, done, r_des, surface=0.012 + 0.015, lead=0.3,
                    stand_off=0.03, above=0.05)
