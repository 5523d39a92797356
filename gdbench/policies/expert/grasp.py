"""Grasp planning: where and at which yaw the top-down hand takes an object. Bowls are pinched by
the rim on the side facing the robot (or the freest side); boxes, cans and bottles across their
narrow axis; round things from whatever direction the hand already closes in."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gdbench.geometry import wrap_half_pi
from gdbench.policies.expert.motion import Goal, Hand, Scene
from gdbench.policies.expert.regions import part_below_another

NEAR_HOME = 0.25  # metres (horizontal) from the hand's home within which a rim's side is the wrist's choice


def plan_grasp(scene: Scene, hand: Hand, goal: Goal, rim_facing_robot: bool = True) -> tuple[dict[str, Any], float]:
    """The grasp of the goal's subject (a fresh memo for the pick-and-place skill: grasp point, hand
    yaw, the point's offset from the object's centre, the grasp kind) and the object's bottom height.
    A rim is pinched on the side facing the robot, or (``rim_facing_robot`` off) on either side across
    the line the hand closes along at its start, which needs no turn of the wrist, unless the object
    stands far from the hand's home (then on the side facing home, where the arm reaches down)."""
    subject = goal.subject
    info = scene.objects[subject]
    c, r = scene.pose(subject)
    g = info["grasp"]
    bottom = c[2] + info["bottom"]
    if g["kind"] == "rim":
        if rim_facing_robot:
            u_angle = free_rim_direction(scene, subject, c[:2], g["radius"], rim_preference(scene, goal))
        elif np.linalg.norm(hand.home[:2] - c[:2]) < NEAR_HOME:
            u_angle = free_rim_direction(scene, subject, c[:2], g["radius"], hand.axis0, period=math.pi)
        else:  # far out, where the arm barely reaches down: the side facing the hand's home
            to_home = hand.home[:2] - c[:2]
            u_angle = free_rim_direction(scene, subject, c[:2], g["radius"], math.atan2(to_home[1], to_home[0]))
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
    return {"point": point, "yaw": yaw, "offset": point - c, "kind": g["kind"]}, bottom


def free_rim_direction(scene: Scene, subject: str, c: np.ndarray, radius: float, prefer: float = math.pi,
                       period: float = 2 * math.pi) -> float:
    """Side of the rim to pinch: ``prefer`` (facing the robot; with ``period`` pi, either end of that
    line) unless a neighbour sits there."""
    best, best_score = math.pi, -1e9
    for k in range(16):
        a = prefer + 2 * math.pi * k / 16
        finger = c + (radius + 0.03) * np.array([math.cos(a), math.sin(a)])
        clearance = 1.0
        for name, info in scene.objects.items():
            if name == subject or info["fixture"]:
                continue
            p = np.asarray(scene.priv[name][:2])
            clearance = min(clearance, float(np.linalg.norm(finger - p)) - info["radius"])
        score = min(clearance, 0.04) - 0.01 * abs(math.remainder(a - prefer, period))
        if score > best_score:
            best, best_score = a, score
    return best


def rim_preference(scene: Scene, goal: Goal) -> float:
    """Preferred rim side to pinch (world angle from the centre): facing the robot (pi), but across
    a drawer's slide when the object goes into a drawer with drawers above it, so the hand (long
    along the pinch) stays clear of the drawer fronts above."""
    target, region = goal.target, goal.region
    part = scene.objects[target].get("parts", {}).get(region) if target else None
    if part is None or part["joint"] != "slide" or not part_below_another(scene.objects, target, region):
        return math.pi
    u = scene.pose(target)[1] @ np.asarray(part["axis"])
    a = math.atan2(u[1], u[0]) - math.pi / 2
    away = np.asarray(scene.priv[goal.subject][:2]) - np.asarray(scene.priv[target][:2])
    return a if math.cos(a) * away[0] + math.sin(a) * away[1] >= 0 else a + math.pi  # the side away from the drawer
