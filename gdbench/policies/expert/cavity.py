"""(Kitchens) taking an object out of a cavity with a roof (a cabinet, a microwave, under a coffee
machine's spout arm), where the hand and wrist would not fit above it: the open hand comes level
with the grasp in front of the opening, slides in, closes (the pick skill's phases), and draws the
object out low before it is lifted. A low box near a side wall is first nudged towards the middle."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gdbench.geometry import rot_z, wrap_half_pi
from gdbench.geometry import rotation_angle as angle_of
from gdbench.policies.expert.motion import CLOSE, OPEN, Hand, Phase, Scene, Step


def inside_pick(scene: Scene, hand: Hand, ph: Phase, g: dict[str, Any], subject: str, point: np.ndarray,
                yaw: float, pos: np.ndarray) -> Step:
    """The phases ``approach``, ``slide_in``, ``pull_out`` (and ``nudge_*``) of a pick from a cavity;
    ``g`` is the pick skill's memo (``g["inside"]``: the fixture and region the object stands in)."""
    fixture, region = g["inside"]
    fpos, fr = scene.pose(fixture)
    reg = scene.objects[fixture]["regions"][region]
    info = scene.objects[subject]
    ux, uy = fr[:, 0], fr[:, 1]
    center = fpos + fr @ np.asarray(reg["center"])
    front = center - reg["half"][0] * ux
    r_s = info["radius"]
    if "inside_mode" not in g:
        # fingers closing across the opening (the hand is 21 cm wide along its closing) slide in
        # level with the grasp when the object stands near the middle; otherwise (round things)
        # the fingers close along the way in and the hand comes in above the object
        closing = (rot_z(yaw) @ hand.r0)[:, 0]
        room = reg["half"][1] - 0.115
        lateral = float((point - center) @ uy)
        if (info["grasp"] or {}).get("round") and abs(lateral) > room:
            yaw = g["yaw"] = wrap_half_pi(math.atan2(ux[1], ux[0]) - hand.axis0)
            g["inside_mode"] = "over"
        elif abs(float(closing @ ux)) > 0.7:
            g["inside_mode"] = "over"
        else:
            g["inside_mode"] = "slide"
            if abs(lateral) > room and info["top"] - info["bottom"] < 0.045:
                ph.enter("nudge_in")  # a low box near a side wall: pushed towards the middle first
                g["nudge_side"] = 1.0 if lateral > 0 else -1.0
    if ph.name.startswith("nudge"):
        return nudge(scene, hand, ph, g["nudge_side"], subject, center, ux, uy, front, pos)
    over = g["inside_mode"] == "over"
    c = np.asarray(scene.priv[subject][:3], dtype=np.float64)
    if over:
        level = max(point[2], c[2] + info["top"] + 0.028)
    else:  # the object's top passes below the palm (2.8 cm above the grip site)
        level = max(point[2], c[2] + info["top"] - 0.022)
        if ph.name == "approach":
            point = g["point"] = np.array([point[0], point[1], level])
    out = point + (float((front - point) @ ux) - (r_s + 0.10)) * ux
    r_des = rot_z(yaw) @ hand.r0
    if ph.name == "approach":
        hand.speed = 1.0
        if ph.steps <= 45 and angle_of(r_des @ hand.rot.T) > 0.6:
            return pos, yaw, OPEN  # turn the wrist first, where the hand is
        goal = np.array([out[0], out[1], level])
        if ((np.linalg.norm(goal - pos) < 0.01 and angle_of(r_des @ hand.rot.T) < 0.08)
                or ph.steps > 120):
            ph.enter("slide_in")
        return goal, yaw, OPEN
    if ph.name == "slide_in":
        hand.speed = 0.5
        goal = np.array([point[0], point[1], level])
        if np.linalg.norm(goal - pos) < 0.008 or ph.steps > 70:
            ph.enter("descend" if over else "close")
        return goal, yaw, OPEN
    if ph.name == "pull_out":
        hand.speed = 0.6
        if float((pos - front) @ ux) < -(r_s + 0.05) or ph.steps > 70:
            ph.enter("lift")
        return out + np.array([0.0, 0.0, 0.02]), yaw, CLOSE
    raise AssertionError(f"unknown phase {ph.name}")


def nudge(scene: Scene, hand: Hand, ph: Phase, sgn: float, subject: str, center: np.ndarray, ux: np.ndarray,
          uy: np.ndarray, front: np.ndarray, pos: np.ndarray) -> Step:
    """Push a low box standing near a cavity's side wall (on side ``sgn`` of ``uy``) towards the
    middle: the closed fingers (closing along the way in, so the hand is narrow across) come in beside
    it on the wall's side, the hand's body above the box, push it across, and go out again; then it is
    taken as usual."""
    info = scene.objects[subject]
    c, r = scene.pose(subject)
    half_across = abs(float(r[:, 0] @ uy)) * info["half_size"][0] + abs(float(r[:, 1] @ uy)) * info["half_size"][1]
    floor = c[2] + info["bottom"]
    level = floor + 0.02
    yaw = wrap_half_pi(math.atan2(ux[1], ux[0]) - hand.axis0)
    lateral = float((c - center) @ uy)
    beside = c + sgn * (half_across + 0.014) * uy
    depth = float((c - front) @ ux)
    out = front + float((beside - front) @ uy) * uy - 0.12 * ux
    if ph.name == "nudge_in":
        hand.speed = 1.0
        goal = np.array([out[0], out[1], level])
        if np.linalg.norm(goal - pos) < 0.012 or ph.steps > 120:
            ph.enter("nudge_slide")
        return goal, yaw, CLOSE
    if ph.name == "nudge_slide":
        hand.speed = 0.5
        goal = front + depth * ux + float((beside - front) @ uy) * uy
        goal[2] = level
        if np.linalg.norm(goal - pos) < 0.01 or ph.steps > 60:
            ph.enter("nudge_push")
        return goal, yaw, CLOSE
    if ph.name == "nudge_push":
        hand.speed = 0.4
        want = sgn * 0.01
        if (lateral - want) * sgn < 0.005 or ph.steps > 80:
            ph.enter("nudge_out")
        goal = pos + (want - lateral) * uy
        goal[2] = level
        return goal, yaw, CLOSE
    if ph.name == "nudge_out":
        hand.speed = 0.7
        goal = np.array([pos[0], pos[1], level]) - float((pos - out) @ ux) * ux
        if float((pos - front) @ ux) < -0.08 or ph.steps > 60:
            ph.enter("approach")  # planned afresh, the box now nearer the middle
        return goal, yaw, CLOSE
    raise AssertionError(f"unknown phase {ph.name}")
