"""(Kitchens) taking an object out of a cavity with a roof (a cabinet, a microwave, under a coffee
machine's spout arm), where the hand and wrist would not fit above it: the open hand comes level
with the grasp in front of the opening, slides in, closes (the pick skill's phases), and draws the
object out low before it is lifted. A low box near a side wall is first nudged towards the middle.

:data:`CAVITY_PHASES` are the pick-and-place skill's phases for such a pick (``approach``,
``slide_in``, ``pull_out`` and the ``nudge_*`` ones); they read the skill's :class:`PickStep`.
"""

from __future__ import annotations

import math

import numpy as np

from gdbench.geometry import rot_z, wrap_half_pi
from gdbench.geometry import rotation_angle as angle_of
from gdbench.policies.expert.grasp import Grasp, PickStep
from gdbench.policies.expert.motion import CLOSE, OPEN, Hand, Scene, Step
from gdbench.policies.expert.phases import Phase, Progress


class Opening:
    """The enclosed region an object stands in: the fixture's axes (``ux`` into the fixture), the
    region's centre and the middle of its open front."""

    def __init__(self, scene: Scene, inside: tuple[str, str]) -> None:
        fixture, region = inside
        fpos, fr = scene.pose(fixture)
        self.reg = scene.objects[fixture]["regions"][region]
        self.ux, self.uy = fr[:, 0], fr[:, 1]
        self.center = fpos + fr @ np.asarray(self.reg["center"])
        self.front = self.center - self.reg["half"][0] * self.ux


def choose_way_in(scene: Scene, hand: Hand, ph: Progress, g: Grasp, subject: str) -> None:
    """How the attempt ``g`` goes in (at its first step): fingers closing across the opening (the hand
    is 21 cm wide along its closing) slide in level with the grasp when the object stands near the
    middle; otherwise (round things) the fingers close along the way in and the hand comes in above
    the object. A low box near a side wall is pushed towards the middle first (``nudge_in``)."""
    assert g.inside is not None
    o = Opening(scene, g.inside)
    info = scene.objects[subject]
    closing = (rot_z(g.yaw) @ hand.r0)[:, 0]
    room = o.reg["half"][1] - 0.115
    lateral = float((g.point - o.center) @ o.uy)
    if (info["grasp"] or {}).get("round") and abs(lateral) > room:
        g.yaw = wrap_half_pi(math.atan2(o.ux[1], o.ux[0]) - hand.axis0)
        g.way_in = "over"
    elif abs(float(closing @ o.ux)) > 0.7:
        g.way_in = "over"
    else:
        g.way_in = "slide"
        if abs(lateral) > room and info["top"] - info["bottom"] < 0.045:
            ph.enter("nudge_in")  # a low box near a side wall: pushed towards the middle first
            g.nudge_side = 1.0 if lateral > 0 else -1.0


def way_in_level(c: PickStep) -> float:
    """The grasp's height on the way in: above the object's top (``over``), or level with the grasp
    with the object's top passing below the palm (2.8 cm above the grip site)."""
    top = c.c[2] + c.info["top"]
    if c.g.way_in == "over":
        return max(c.g.point[2], top + 0.028)
    return max(c.g.point[2], top - 0.022)


def _out(c: PickStep) -> np.ndarray:
    """In front of the opening, on the line the grasp goes in along."""
    assert c.g.inside is not None
    o = Opening(c.scene, c.g.inside)
    point = c.g.point
    return point + (float((o.front - point) @ o.ux) - (c.info["radius"] + 0.10)) * o.ux


def _turning(c: PickStep) -> bool:
    return bool(c.steps <= 45 and angle_of(rot_z(c.g.yaw) @ c.hand.r0 @ c.hand.rot.T) > 0.6)


def _front_of_grasp(c: PickStep) -> np.ndarray:
    out = _out(c)
    return np.array([out[0], out[1], way_in_level(c)])


def _in_front(c: PickStep) -> Step:
    if _turning(c):
        return c.pos, c.g.yaw, OPEN  # turn the wrist first, where the hand is
    return _front_of_grasp(c), c.g.yaw, OPEN


def _lined_up(c: PickStep) -> bool:
    return bool(np.linalg.norm(_front_of_grasp(c) - c.pos) < 0.01
                and angle_of(rot_z(c.g.yaw) @ c.hand.r0 @ c.hand.rot.T) < 0.08)


def _slid_in(c: PickStep) -> np.ndarray:
    return np.array([c.g.point[0], c.g.point[1], way_in_level(c)])


SLIDE_TIMEOUT = 70  # steps to slide in (its exit test goes the way the timeout does)


def _slid_in_exit(c: PickStep) -> bool | str:
    """At the grasp (or out of time, the same way): closed there, or (``over``) lowered onto it first."""
    if np.linalg.norm(_slid_in(c) - c.pos) < 0.008 or c.steps > SLIDE_TIMEOUT:
        return "descend" if c.g.way_in == "over" else "close"
    return False


def _drawn_out(c: PickStep) -> bool:
    assert c.g.inside is not None
    o = Opening(c.scene, c.g.inside)
    return float((c.pos - o.front) @ o.ux) < -(c.info["radius"] + 0.05)


class Nudge:
    """Pushing a low box standing near a cavity's side wall (on side ``g.nudge_side`` of ``uy``)
    towards the middle: the closed fingers (closing along the way in, so the hand is narrow across)
    come in beside it on the wall's side, the hand's body above the box, push it across, and go out
    again; then it is taken as usual."""

    def __init__(self, c: PickStep) -> None:
        assert c.g.inside is not None
        o = self.o = Opening(c.scene, c.g.inside)
        info = c.info
        self.sgn = sgn = c.g.nudge_side
        box, r = c.scene.pose(c.goal.subject)
        ux, uy = o.ux, o.uy
        half_across = (abs(float(r[:, 0] @ uy)) * info["half_size"][0]
                       + abs(float(r[:, 1] @ uy)) * info["half_size"][1])
        self.level = box[2] + info["bottom"] + 0.02
        self.yaw = wrap_half_pi(math.atan2(ux[1], ux[0]) - c.hand.axis0)
        self.lateral = float((box - o.center) @ uy)
        self.beside = box + sgn * (half_across + 0.014) * uy
        self.depth = float((box - o.front) @ ux)
        self.out = o.front + float((self.beside - o.front) @ uy) * uy - 0.12 * ux


def _nudge_in(c: PickStep) -> np.ndarray:
    n = Nudge(c)
    return np.array([n.out[0], n.out[1], n.level])


def _nudge_slide(c: PickStep) -> np.ndarray:
    n = Nudge(c)
    goal = n.o.front + n.depth * n.o.ux + float((n.beside - n.o.front) @ n.o.uy) * n.o.uy
    goal[2] = n.level
    return goal


def _nudge_push(c: PickStep) -> np.ndarray:
    n = Nudge(c)
    goal = c.pos + (n.sgn * 0.01 - n.lateral) * n.o.uy
    goal[2] = n.level
    return goal


def _nudge_out(c: PickStep) -> np.ndarray:
    n = Nudge(c)
    return np.array([c.pos[0], c.pos[1], n.level]) - float((c.pos - n.out) @ n.o.ux) * n.o.ux


def _pushed_across(c: PickStep) -> bool:
    n = Nudge(c)
    return (n.lateral - n.sgn * 0.01) * n.sgn < 0.005


CAVITY_PHASES: tuple[Phase[PickStep], ...] = (
    Phase("approach", _in_front, speed=1.0, exit=_lined_up, timeout=120, then="slide_in"),
    Phase("slide_in", lambda c: (_slid_in(c), c.g.yaw, OPEN), speed=0.5, exit=_slid_in_exit, timeout=SLIDE_TIMEOUT,
          then="close"),
    Phase("pull_out", lambda c: (_out(c) + np.array([0.0, 0.0, 0.02]), c.g.yaw, CLOSE), speed=0.6, exit=_drawn_out,
          timeout=70, then="lift"),
    Phase("nudge_in", lambda c: (_nudge_in(c), Nudge(c).yaw, CLOSE), speed=1.0, timeout=120, then="nudge_slide",
          exit=lambda c: np.linalg.norm(_nudge_in(c) - c.pos) < 0.012),
    Phase("nudge_slide", lambda c: (_nudge_slide(c), Nudge(c).yaw, CLOSE), speed=0.5, timeout=60, then="nudge_push",
          exit=lambda c: np.linalg.norm(_nudge_slide(c) - c.pos) < 0.01),
    Phase("nudge_push", lambda c: (_nudge_push(c), Nudge(c).yaw, CLOSE), speed=0.4, exit=_pushed_across, timeout=80,
          then="nudge_out"),
    # then planned afresh, the box now nearer the middle
    Phase("nudge_out", lambda c: (_nudge_out(c), Nudge(c).yaw, CLOSE), speed=0.7, timeout=60, then="approach",
          exit=lambda c: float((c.pos - Nudge(c).o.front) @ Nudge(c).o.ux) < -0.08),
)
