"""Where things go: target regions in the world (regions of a moving part follow the part), which
regions are entered from the front, and which region an object stands in."""

from __future__ import annotations

from typing import Any

import numpy as np

from gdbench.policies.expert.motion import Scene


def part_region(parts: dict[str, Any], region: str, pred: str) -> dict[str, Any]:
    """The region of a moving part a goal names: its inside for ``In``, else its top."""
    return parts[region]["regions"]["inside" if pred == "In" else "top"]


def target_center(scene: Scene, target: str, region: str, pred: str) -> tuple[np.ndarray, float]:
    """World centre of the target region and the height of its floor/surface (regions of a
    moving part, such as a drawer's inside, are read in the part's current frame)."""
    parts = scene.objects[target].get("parts", {})
    if region in parts:
        c, r, _ = scene.part(target, region)
        reg = part_region(parts, region, pred)
    else:
        c, r = scene.pose(target)
        reg = scene.objects[target]["regions"][region]
    center = c + r @ np.asarray(reg["center"])
    floor = center[2] - reg["half"][2]
    return center, floor


def region_frame(scene: Scene, target: str, region: str, pred: str) -> tuple[np.ndarray, dict[str, Any]]:
    """Rotation of the frame a target region is expressed in, and the region's description."""
    parts = scene.objects[target].get("parts", {})
    if region in parts:
        _, r, _ = scene.part(target, region)
        return r, part_region(parts, region, pred)
    return scene.pose(target)[1], scene.objects[target]["regions"][region]


def part_below_another(objects: dict[str, Any], fixture: str, part: str) -> bool:
    """``part`` is a moving part of ``fixture`` with another part above it (a lower drawer), by the
    heights of their handles in the fixture (the official cabinets' drawers all have their frames at
    the fixture's origin, so the frames' heights alone tell them apart nowhere)."""
    parts = objects[fixture].get("parts", {})
    if part not in parts:
        return False

    def height(q: dict[str, Any]) -> float:
        return float(q["pos"][2]) + float(q["handle"][2])

    z = height(parts[part])
    return any(height(q) > z + 0.02 for name, q in parts.items() if name != part)


def enclosed(objects: dict[str, Any], target: str, region: str, kitchen_fixtures: bool) -> bool:
    """A fixture's own region with a roof above it (a microwave's cavity): entered from the front (-x).
    With ``kitchen_fixtures`` (RoboCasa-style fixtures) a spot with the fixture reaching far above it
    (a coffee machine's spout arm) is one too, and a region of a fixture without a top (a sink) is not."""
    info = objects[target]
    reg = info["regions"].get(region)
    if kitchen_fixtures and info["fixture"] and reg is not None and not reg.get("table"):
        if reg["half"][2] == 0:
            return reg["center"][2] + 0.15 < info["top"]
        if "top" not in info["regions"]:
            return False  # no roof: a sink's bounding box reaches up only for its faucet
    if not info["fixture"] or reg is None or reg["half"][2] == 0:
        return False
    return reg["center"][2] + reg["half"][2] < info["top"] - 0.005


def enclosing(scene: Scene, subject: str, kitchen_fixtures: bool) -> tuple[str, str] | None:
    """The fixture's enclosed region the subject stands in: a cabinet's or a microwave's inside,
    or a spot with the fixture reaching over it (a coffee machine's, under the spout arm)."""
    c = np.asarray(scene.priv[subject][:3], dtype=np.float64)
    for name, info in scene.objects.items():
        if not info["fixture"]:
            continue
        for region, reg in info["regions"].items():
            if not enclosed(scene.objects, name, region, kitchen_fixtures):
                continue
            fpos, fr = scene.pose(name)
            rel = fr.T @ (c - fpos) - np.asarray(reg["center"])
            half = np.asarray(reg["half"]) + 0.01
            if reg["half"][2] == 0:  # a spot: the object stands on it
                inside = bool(np.all(np.abs(rel[:2]) <= half[:2]) and 0.0 <= rel[2] <= 0.2)
            else:
                inside = bool(np.all(np.abs(rel) <= half))
            if inside:
                return name, region
    return None
