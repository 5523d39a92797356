"""Pick and place (``On`` / ``In`` goals): approach above the grasp, descend, close, lift to a
carry height that clears everything on the way, carry the object (servoing the *object's*
position, not the hand's, onto the target region), lower, release, retreat. A failed grasp (the
object did not come up) is retried. Regions with a roof are entered from the front; with kitchen
fixtures, objects standing in a cavity are taken out from the front (:mod:`.cavity`).

The phases are tables (:data:`PICK_PHASES`, :data:`PLACE_PHASES`, the front entry's
:data:`FRONT_ENTRY_PHASES` and the cavity's), combined into one :class:`~.phases.Ladder` per way
of picking and placing (:data:`LADDERS`); an attempt's state is a :class:`~.grasp.Grasp`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gdbench.geometry import rot_z, wrap_half_pi
from gdbench.geometry import rotation_angle as angle_of
from gdbench.policies.expert.cavity import CAVITY_PHASES, choose_way_in, way_in_level
from gdbench.policies.expert.grasp import Grasp, PickStep, plan_grasp
from gdbench.policies.expert.motion import CLOSE, HOLD, OPEN, Goal, Hand, Scene, Step
from gdbench.policies.expert.phases import Ladder, Phase, Progress, held
from gdbench.policies.expert.regions import (
    enclosed,
    enclosing,
    part_below_another,
    region_frame,
    target_center,
)

# -- picking: approach above the grasp, descend, close, lift (or open and try again)


def _hover(c: PickStep) -> np.ndarray:
    """Above the grasp, and with the fingertips clear of the object's top (tall bottles)."""
    point = c.g.point
    return point + np.array([0, 0, max(0.09, c.c[2] + c.info["top"] + 0.04 - point[2])])


def _open_grip(c: PickStep) -> float:
    """Rims are pinched with a half-open hand (close for 3 steps, then hold) so the outer finger fits
    between a bowl and the wall of a drawer; bodies are approached fully open."""
    return (CLOSE if c.steps <= 3 else HOLD) if c.g.kind == "rim" else OPEN


def _approach(c: PickStep) -> Step:
    hand, pos, yaw = c.hand, c.pos, c.g.yaw
    if c.steps <= 45 and angle_of(rot_z(yaw) @ hand.r0 @ hand.rot.T) > 0.6:
        # a big turn (from a drawer's horizontal grasp, say): first back to the arm's home, where the
        # wrist turns freely, then turn, then go
        if hand.far_from_home(pos):
            return hand.toward_home(pos), hand.rot, _open_grip(c)
        return pos, rot_z(yaw) @ hand.r0, _open_grip(c)
    hover = _hover(c)
    if np.linalg.norm(hover[:2] - pos[:2]) > 0.03:
        # travel at (at least) the current height; drop only once above the grasp, so the fingers
        # never sweep through tall neighbours on the way
        hover = np.array([hover[0], hover[1], max(hover[2], pos[2])])
    return hover, yaw, _open_grip(c)


def _over_grasp(c: PickStep) -> bool:
    hover, pos = _hover(c), c.pos
    aligned = angle_of(rot_z(c.g.yaw) @ c.hand.r0 @ c.hand.rot.T) < 0.08
    return bool(np.linalg.norm(hover[:2] - pos[:2]) < 0.006 and abs(hover[2] - pos[2]) < 0.015 and aligned)


def _closed(c: PickStep) -> bool | str:
    """Closed for 8 steps: the carry height is planned, and the object lifted (or, from a cavity,
    drawn out first, low, the way the hand came in)."""
    if c.steps < 8:
        return False
    goal, g = c.goal, c.g
    center, floor = target_center(c.scene, goal.target, goal.region, goal.pred)
    g.carry_z = carry_height(c.scene, goal, center[:2], c.carry_clearance)
    if c.enclosed:  # entered from the front: carried just above the floor
        g.carry_z = max(floor + 0.02, g.bottom + 0.025)
    if g.inside:  # (kitchens) out of the cavity first, then low round the fixture
        g.carry_z = max(floor, g.bottom) + 0.05
        return "pull_out"
    return True


def _lifted(c: PickStep) -> bool | str:
    if c.steps > 6 and c.bottom < c.g.bottom + 0.015:
        return "regrasp"  # the object did not come up: open and try again
    return c.bottom > c.g.carry_z - 0.02


PICK_PHASES: tuple[Phase[PickStep], ...] = (
    Phase("approach", _approach, speed=1.0, exit=_over_grasp, timeout=110, then="descend"),  # time to turn at home
    Phase("descend", lambda c: (c.g.point, c.g.yaw, HOLD if c.g.kind == "rim" else OPEN), speed=0.5,  # half-open
          exit=lambda c: np.linalg.norm(c.g.point - c.pos) < 0.006, timeout=40, then="close"),
    Phase("close", lambda c: (c.g.point, c.g.yaw, CLOSE), exit=_closed, then="lift"),
    Phase("lift", lambda c: (np.array([c.pos[0], c.pos[1], c.pos[2] + (c.g.carry_z - c.bottom)]), c.g.yaw, CLOSE),
          speed=1.0, exit=_lifted, timeout=40, then="carry"),
    Phase("regrasp", lambda c: (c.pos + np.array([0, 0, 0.03]), c.g.yaw, OPEN), timeout=8, then="approach"),
)

# -- placing: carry over the spot, lower, release, retreat (regions with a roof: entered from the front)


def _spot(c: PickStep) -> tuple[np.ndarray, float]:
    """Where the subject goes (world) and the region's floor height."""
    goal = c.goal
    center, floor = target_center(c.scene, goal.target, goal.region, goal.pred)
    return goal_spot(c.scene, goal, center, c.g, c.kitchen_fixtures), floor


def _yaw(c: PickStep) -> float:
    return aligned_yaw(c.scene, c.name, c.goal, c.g)


def _carry(c: PickStep) -> Step:
    center, _ = _spot(c)
    yaw = _yaw(c)
    err = center[:2] - c.c[:2]
    if c.g.inside:  # (kitchens) out of a cavity: across in front of the fixture, then in
        fr = c.scene.pose(c.g.inside[0])[1]
        across = float(err @ fr[:2, 1]) * fr[:2, 1]
        if np.linalg.norm(across) > 0.02 and c.steps <= 80:
            err = across
    return c.pos + np.array([err[0], err[1], c.g.carry_z - c.bottom]), yaw, CLOSE


def _over_spot(c: PickStep) -> bool:
    center, _ = _spot(c)
    return bool(np.linalg.norm(center[:2] - c.c[:2]) < 0.012 and yaw_reached(c.scene, c.goal.subject, c.g))


def _release_bottom(c: PickStep) -> float:
    return _spot(c)[1] + (0.012 if c.goal.pred == "On" else 0.02)


def _lower(c: PickStep) -> Step:
    center, _ = _spot(c)
    yaw = _yaw(c)
    err = center[:2] - c.c[:2]
    goal_pos = c.pos + np.array([err[0], err[1], _release_bottom(c) - c.bottom])
    if c.g.yaw_want is not None and np.linalg.norm(err) > 0.006:
        goal_pos[2] = c.pos[2]  # a tight slot: line up over it before going down
    return goal_pos, yaw, CLOSE


PLACE_PHASES: tuple[Phase[PickStep], ...] = (
    Phase("carry", _carry, speed=1.0, exit=_over_spot, timeout=lambda c: 140 if c.g.inside else 60, then="lower"),
    Phase("lower", _lower, speed=0.5, exit=lambda c: c.bottom < _release_bottom(c) + 0.006, timeout=50,
          then="release"),
    Phase("release", lambda c: (c.pos, _yaw(c), OPEN), then="retreat",
          exit=lambda c: c.steps >= 6 and ("withdraw" if c.enclosed else True)),
    Phase("retreat", lambda c: (c.pos + np.array([0, 0, 0.05]), _yaw(c), OPEN), speed=1.0, exit=held(10)),
)


class FrontEntry:
    """A region with a roof: its open front, the fixture's axes (``ux`` in) and the entry in front of
    the spot."""

    def __init__(self, c: PickStep) -> None:
        goal = c.goal
        tpos, tr = c.scene.pose(goal.target)
        self.tr = tr
        reg = c.scene.objects[goal.target]["regions"][goal.region]
        self.front = tpos + tr @ (np.asarray(reg["center"]) - np.array([reg["half"][0], 0.0, 0.0]))
        self.ux = tr[:, 0]
        self.r_s = c.scene.objects[goal.subject]["radius"]

    def aim(self, c: PickStep) -> np.ndarray:
        """Where the object is carried to: low in front of the opening (``carry``), then in along
        the fixture's +x to the spot (``insert``)."""
        spot, _ = _spot(c)
        ux, uy, front, obj = self.ux, self.tr[:, 1], self.front, c.c
        entry = front + float((spot - front) @ uy) * uy - (self.r_s + 0.06) * ux
        if c.name != "carry":
            return spot
        if (c.kitchen_fixtures and float((obj - front) @ ux) > -(self.r_s + 0.04)
                and abs(float((obj - entry) @ uy)) > 0.03):
            # (kitchens) the object starts beside the opening (a counter patch next to a cabinet): out
            # in front of it first, then across, so the hand's ends stay clear of the fixture's side walls
            aim = obj + float((entry - obj) @ ux) * ux
            return entry if abs(float((obj - aim) @ ux)) < 0.02 else aim
        return entry


def _enter(c: PickStep) -> Step:
    err = FrontEntry(c).aim(c)[:2] - c.c[:2]
    return c.pos + np.array([err[0], err[1], c.g.carry_z - c.bottom]), _yaw(c), CLOSE


def _entry_err(c: PickStep) -> float:
    return float(np.linalg.norm(FrontEntry(c).aim(c)[:2] - c.c[:2]))


def _withdraw(c: PickStep) -> Step:
    f = FrontEntry(c)
    out = f.front - (0.12 + f.r_s) * f.ux
    return np.array([out[0], out[1], c.pos[2]]), _yaw(c), OPEN


FRONT_ENTRY_PHASES: tuple[Phase[PickStep], ...] = (
    Phase("carry", _enter, speed=1.0, exit=lambda c: _entry_err(c) < 0.015, timeout=80, then="insert"),
    Phase("insert", _enter, speed=0.5, exit=lambda c: _entry_err(c) < 0.012, timeout=60, then="lower"),
    # the open hand out the same way before rising; it starts on the step the hand lets go
    Phase("withdraw", _withdraw, speed=0.8, eager=True, timeout=60, then="retreat",
          exit=lambda c: float((c.pos - FrontEntry(c).front) @ FrontEntry(c).ux) < -0.1),
)

_PICK_PLACE = Ladder(*PICK_PHASES, *PLACE_PHASES)
# by (the object stands in a cavity, the target region is entered from the front)
LADDERS: dict[tuple[bool, bool], Ladder[PickStep]] = {
    (False, False): _PICK_PLACE,
    (True, False): _PICK_PLACE.with_phases(*CAVITY_PHASES),
    (False, True): _PICK_PLACE.with_phases(*FRONT_ENTRY_PHASES),
    (True, True): _PICK_PLACE.with_phases(*CAVITY_PHASES, *FRONT_ENTRY_PHASES),
}


@dataclass
class PickPlace:
    """The pick-and-place skill; one lives for one goal, its state (:class:`Grasp`) for one attempt."""

    carry_clearance: float
    kitchen_fixtures: bool
    rim_facing_robot: bool = True
    grasp: Grasp | None = None  # the attempt at work

    def step(self, scene: Scene, hand: Hand, ph: Progress, goal: Goal, pos: np.ndarray) -> Step:
        ph.steps += 1
        if ph.name == "approach":
            if ph.steps == 1:  # a new attempt
                self.grasp = plan_grasp(scene, hand, goal, self.rim_facing_robot)
                if self.kitchen_fixtures:
                    self.grasp.inside = enclosing(scene, goal.subject, self.kitchen_fixtures)
            assert self.grasp is not None
            self.grasp.point = scene.pose(goal.subject)[0] + self.grasp.offset  # follow the object if nudged
        g = self.grasp
        assert g is not None, "an attempt starts at the approach"
        if g.inside is not None and g.way_in is None:
            choose_way_in(scene, hand, ph, g, goal.subject)
        front = enclosed(scene.objects, goal.target, goal.region, self.kitchen_fixtures)
        c = PickStep(scene, hand, ph, goal, pos, g, kitchen_fixtures=self.kitchen_fixtures,
                     carry_clearance=self.carry_clearance, enclosed=front)
        if g.inside is not None and ph.name == "approach" and g.way_in == "slide":
            g.point = np.array([g.point[0], g.point[1], way_in_level(c)])  # level with the way in
        return LADDERS[g.inside is not None, front].step(ph, c)


def carry_height(scene: Scene, goal: Goal, goal_xy: np.ndarray, clearance: float) -> float:
    """Height for the object's bottom while carried: above everything near the straight path."""
    subject, target, region = goal.subject, goal.target, goal.region
    start = np.asarray(scene.priv[subject][:2], dtype=np.float64)
    seg = goal_xy - start
    length2 = float(seg @ seg) or 1e-9
    reach = scene.objects[subject]["radius"]
    top = float(scene.priv[subject][2]) + scene.objects[subject]["bottom"]
    into_part = region in scene.objects[target].get("parts", {})
    part_top = -np.inf
    if into_part:  # a drawer pulled out of its cabinet: clear the drawer's walls, not the cabinet
        center, floor = target_center(scene, target, region, goal.pred)
        part_top = 2 * center[2] - floor + 0.05  # (the region reaches 2 cm above the walls already)
    for name, info in scene.objects.items():
        if name == subject or (into_part and name == target):
            continue
        p = np.asarray(scene.priv[name][:2], dtype=np.float64)
        s = min(1.0, max(0.0, float((p - start) @ seg) / length2))
        if np.linalg.norm(start + s * seg - p) < info["radius"] + reach + 0.02:
            top = max(top, float(scene.priv[name][2]) + info["top"])
    return max(top + clearance, part_top)


def goal_spot(scene: Scene, goal: Goal, center: np.ndarray, g: Grasp, kitchen_fixtures: bool) -> np.ndarray:
    """Where in the region the subject goes (world). A region named by several goals of the task
    is cut into that many slots along its long side; the slot (or, for a region of one goal, the
    spot near the centre) farthest from the objects already in the region is taken. Chosen once
    per attempt (``g.spot``), in the region's frame, so it follows a moving part."""
    r, reg = region_frame(scene, goal.target, goal.region, goal.pred)
    if g.spot is None:
        best = _choose_spot(scene, goal, center, r, np.asarray(reg["half"][:2]), kitchen_fixtures)
        g.spot = np.array([best[0], best[1], 0.0])
    return center + r @ g.spot


def _spot_candidates(scene: Scene, goal: Goal, center: np.ndarray, r: np.ndarray, half: np.ndarray
                     ) -> list[np.ndarray]:
    """The slots of a region shared by several goals, or a grid of spots the subject fits; of a
    drawer pulled out, those in front of the carcass."""
    subject, target, region = goal.subject, goal.target, goal.region
    r_s = scene.objects[subject]["radius"]
    shared = sum(1 for g in goal.goals if g[2] == target and g[3] == region)
    if shared > 1:
        long = 0 if half[0] >= half[1] else 1
        cands = []
        for k in range(shared):
            v = np.zeros(2)
            v[long] = -half[long] + half[long] * (2 * k + 1) / shared
            cands.append(v)
    else:
        room = np.maximum(half - r_s, 0.0)
        cands = [np.array([fx * room[0], fy * room[1]]) for fx in np.linspace(-1, 1, 7)
                 for fy in np.linspace(-1, 1, 7)]
    if part_below_another(scene.objects, target, region):
        # a drawer pulled out: only the part in front of the carcass (and of the handles of the
        # drawers above, 4 cm out) is open from above; none there, the outermost row
        info = scene.objects[target]
        fpos, fr = scene.pose(target)
        u = fr @ np.asarray(info["parts"][region]["axis"], dtype=np.float64)  # the way the drawer opens
        u = u[:2] / (np.linalg.norm(u[:2]) or 1.0)
        reach = float(np.abs(np.asarray(info["half_size"][:2])) @ np.abs((fr[:2, :2]).T @ u))
        front = float((fpos[:2] + fr[:2, :2] @ np.asarray(info.get("center", (0.0, 0.0))[:2])) @ u) + reach
        out = {i: float((center[:2] + (r @ np.array([v[0], v[1], 0.0]))[:2]) @ u) - front for i, v in enumerate(cands)}
        outside = [cands[i] for i, d in out.items() if d >= r_s + 0.05]
        cands = outside or [cands[i] for i, d in out.items() if d >= max(out.values()) - 1e-6]
    return cands


def _choose_spot(scene: Scene, goal: Goal, center: np.ndarray, r: np.ndarray, half: np.ndarray,
                 kitchen_fixtures: bool) -> np.ndarray:
    """The candidate spot (region frame, 2-D) farthest from the objects already in the region."""
    subject, target, region = goal.subject, goal.target, goal.region
    r_s = scene.objects[subject]["radius"]
    cands = _spot_candidates(scene, goal, center, r, half)
    others = []
    for name, info in scene.objects.items():
        if name in (subject, target) or info["fixture"]:
            continue
        rel = r.T @ (np.asarray(scene.priv[name][:3]) - center)
        if np.all(np.abs(rel[:2]) <= half + info["radius"]) and abs(rel[2]) < 0.15:
            others.append((rel[:2], info["radius"]))

    def score(v: np.ndarray) -> float:
        clear = min((float(np.linalg.norm(v - o)) - ro - r_s for o, ro in others), default=1.0)
        return min(clear, 0.03) - 0.1 * float(np.linalg.norm(v))

    if enclosed(scene.objects, target, region, kitchen_fixtures):  # just far enough in for the door to close
        cands = [np.array([min(-half[0] + r_s + 0.03, 0.0), v[1]]) for v in cands]
    return max(cands, key=score)


def aligned_yaw(scene: Scene, phase: str, goal: Goal, g: Grasp) -> float:
    """Hand yaw for carrying: the grasp's, unless the subject fits the region in one orientation only
    (an upright book and a narrow caddy slot): then turned so the object lines up with the region
    (settled in ``carry`` or ``insert``, once per attempt)."""
    if g.yaw_aligned is not None:
        return g.yaw_aligned
    r, reg = region_frame(scene, goal.target, goal.region, goal.pred)
    info = scene.objects[goal.subject]
    ox, oy = info["half_size"][0], info["half_size"][1]
    hx, hy = reg["half"][0], reg["half"][1]
    if (min(hx, hy) >= max(ox, oy) or phase not in ("carry", "insert")
            or (info["grasp"] or {}).get("kind") == "rim"):  # a bowl held by its rim would swing round
        return g.yaw
    region_yaw = math.atan2(r[1, 0], r[0, 0])
    want = region_yaw if (ox <= hx and oy <= hy) else region_yaw + math.pi / 2
    _, ro = scene.pose(goal.subject)
    delta = wrap_half_pi(want - math.atan2(ro[1, 0], ro[0, 0]))
    g.yaw_aligned = g.yaw + delta
    g.yaw_want = want
    return g.yaw + delta


def yaw_reached(scene: Scene, subject: str, g: Grasp) -> bool:
    """The carried object lines up with the region (when :func:`aligned_yaw` turned it)."""
    if g.yaw_want is None:
        return True
    _, ro = scene.pose(subject)
    return abs(wrap_half_pi(g.yaw_want - math.atan2(ro[1, 0], ro[0, 0]))) < 0.06
