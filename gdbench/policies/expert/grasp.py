"""Grasp planning: where and at which yaw the top-down hand takes an object. Bowls are pinched by
the rim on the side facing the robot (or the freest side); boxes, cans and bottles across their
narrow axis; round things from whatever direction the hand already closes in."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gdbench.geometry import segment_distance, wrap_half_pi
from gdbench.policies.expert.motion import Goal, Hand, Scene
from gdbench.policies.expert.phases import Progress, SkillStep
from gdbench.policies.expert.regions import part_below_another

NEAR_HOME = 0.25  # metres (horizontal) from the hand's home within which a rim's side is the wrist's choice
FRONT_ABOVE_HANDLE = 0.035  # metres a drawer's front reaches above its handle
FINGER_BELOW_GRASP = 0.02  # metres a pinching finger reaches below the grasp point


@dataclass
class Grasp:
    """One attempt of the pick-and-place skill at its goal (its typed state, planned afresh at each
    approach): the grasp, and what the skill settles on the way."""

    point: np.ndarray  # the grasp point (world; it follows the object while the hand approaches)
    yaw: float  # the hand's yaw about the top-down hand
    offset: np.ndarray  # the grasp point's offset from the object's centre
    kind: str  # the grasp's kind: "rim", "body", ...
    bottom: float  # the object's bottom height when the attempt started
    inside: tuple[str, str] | None = None  # (kitchens) the fixture and enclosed region it stands in
    way_in: str | None = None  # (from a cavity) "slide": level with the grasp, or "over": above the object
    nudge_side: float = 0.0  # (from a cavity) the side wall a low box is nudged away from (sign along y)
    carry_z: float = 0.0  # the object's bottom height while carried
    spot: np.ndarray | None = None  # where in the target region it goes (the region's frame)
    yaw_aligned: float | None = None  # the hand's yaw that lines the object up with a tight region
    yaw_want: float | None = None  # the object's yaw in that region


class PickStep(SkillStep):
    """The pick-and-place skill at one step: its attempt, the subject's pose and bottom, the phase
    it began the step in (``name``), whether the target region is entered from the front."""

    def __init__(self, scene: Scene, hand: Hand, ph: Progress, goal: Goal, pos: np.ndarray, g: Grasp, *,
                 kitchen_fixtures: bool, carry_clearance: float, enclosed: bool) -> None:
        super().__init__(scene, hand, ph, goal, pos)
        self.g = g
        self.name = ph.name
        self.kitchen_fixtures, self.carry_clearance, self.enclosed = kitchen_fixtures, carry_clearance, enclosed
        self.info = scene.objects[goal.subject]
        self.c, _ = scene.pose(goal.subject)
        self.bottom = self.c[2] + self.info["bottom"]


def plan_grasp(scene: Scene, hand: Hand, goal: Goal, rim_facing_robot: bool = True) -> Grasp:
    """The grasp of the goal's subject (a fresh attempt for the pick-and-place skill: grasp point, hand
    yaw, the point's offset from the object's centre, the grasp kind, the object's bottom height).
    A rim is pinched across the slide of a low drawer it goes into (:func:`rim_across_slide`), else on
    the side facing the robot, or (``rim_facing_robot`` off) on either side across the line the hand
    closes along at its start, which needs no turn of the wrist, unless the object stands far from the
    hand's home (then on the side facing home, where the arm reaches down)."""
    subject = goal.subject
    info = scene.objects[subject]
    c, r = scene.pose(subject)
    g = info["grasp"]
    bottom = c[2] + info["bottom"]
    if g["kind"] == "rim":
        across = rim_across_slide(scene, goal)
        period = 2 * math.pi
        if rim_facing_robot or across is not None:
            prefer = math.pi if across is None else across
        elif np.linalg.norm(hand.home[:2] - c[:2]) < NEAR_HOME:
            prefer, period = hand.axis0, math.pi
        else:  # far out, where the arm barely reaches down: the side facing the hand's home
            to_home = hand.home[:2] - c[:2]
            prefer = math.atan2(to_home[1], to_home[0])
        u_angle = free_rim_direction(scene, subject, c[:2], g["radius"], prefer, period,
                                     finger_z=bottom + g["z"] - FINGER_BELOW_GRASP)
        u = np.array([math.cos(u_angle), math.sin(u_angle)])
        point = np.array([c[0] + g["radius"] * u[0], c[1] + g["radius"] * u[1], bottom + g["z"]])
        closing = u_angle
    elif g.get("round"):
        closing = math.atan2(hand.rot[1, 0], hand.rot[0, 0])  # any direction will do: keep the hand's
        point = np.array([c[0], c[1], bottom + g["z"]])
    else:
        local = r[:, g["axis"]]
        closing = math.atan2(local[1], local[0])
        point = np.array([c[0], c[1], bottom + g["z"]])
    yaw = wrap_half_pi(closing - hand.axis0)
    return Grasp(point, yaw, point - c, g["kind"], bottom)


def drawer_fronts(scene: Scene, subject: str, finger_z: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The fronts of the fixtures' drawers where they stand now (xy segments along each handle's bar,
    as wide as the carcass) that reach above ``finger_z``, where a finger pinching the subject goes
    down to: what an outer finger can meet beside a drawer pulled out. The front of a drawer the
    subject stands in is its container's wall, not in the way of a pinch from inside."""
    out = []
    at = np.asarray(scene.priv[subject][:2], dtype=np.float64)
    for name, info in scene.objects.items():
        for part, spec in (info.get("parts") or {}).items():
            key = f"{name}.{part}"
            if spec.get("joint") != "slide" or key not in scene.priv:
                continue
            ppos, prot, _ = scene.part(name, part)
            handle = ppos + prot @ np.asarray(spec["handle"], dtype=np.float64)
            if handle[2] + FRONT_ABOVE_HANDLE < finger_z:
                continue  # below the finger (a lower drawer under the subject's)
            bar = prot[:, spec["handle_axis"]]
            half = float(np.abs(np.asarray(info["half_size"], dtype=np.float64)) @ np.abs(scene.rot(name).T @ bar))
            u = scene.rot(name) @ np.asarray(spec["axis"], dtype=np.float64)  # the way it opens
            rel = at - handle[:2]
            if float(rel @ u[:2]) < 0 and abs(float(rel @ bar[:2])) < half:
                continue  # behind this front: the subject is in the drawer (or the carcass behind it)
            out.append((handle[:2] - half * bar[:2], handle[:2] + half * bar[:2]))
    return out


def free_rim_direction(scene: Scene, subject: str, c: np.ndarray, radius: float, prefer: float = math.pi,
                       period: float = 2 * math.pi, finger_z: float = -math.inf) -> float:
    """Side of the rim to pinch: ``prefer`` (facing the robot; with ``period`` pi, either end of that
    line) unless a neighbour or a drawer's front reaching above ``finger_z`` (:func:`drawer_fronts`)
    is there."""
    best, best_score = math.pi, -1e9
    fronts = drawer_fronts(scene, subject, finger_z)
    for k in range(16):
        a = prefer + 2 * math.pi * k / 16
        finger = c + (radius + 0.03) * np.array([math.cos(a), math.sin(a)])
        clearance = min((segment_distance(finger, p, q) - 0.01 for p, q in fronts), default=1.0)
        for name, info in scene.objects.items():
            if name == subject or info["fixture"]:
                continue
            p = np.asarray(scene.priv[name][:2])
            clearance = min(clearance, float(np.linalg.norm(finger - p)) - info["radius"])
        score = min(clearance, 0.04) - 0.01 * abs(math.remainder(a - prefer, period))
        if score > best_score:
            best, best_score = a, score
    return best


def rim_across_slide(scene: Scene, goal: Goal) -> float | None:
    """The rim side to pinch (world angle from the centre) when the object goes into a drawer with
    drawers above it: across the drawer's slide, on the side away from the drawer, so the hand (long
    along the pinch) stays clear of the drawer fronts above; None for any other goal."""
    target, region = goal.target, goal.region
    part = scene.objects[target].get("parts", {}).get(region) if target else None
    if part is None or part["joint"] != "slide" or not part_below_another(scene.objects, target, region):
        return None
    u = scene.pose(target)[1] @ np.asarray(part["axis"])
    a = math.atan2(u[1], u[0]) - math.pi / 2
    away = np.asarray(scene.priv[goal.subject][:2]) - np.asarray(scene.priv[target][:2])
    return a if math.cos(a) * away[0] + math.sin(a) * away[1] >= 0 else a + math.pi  # the side away from the drawer

