"""Collision-free sampling of a task's initial object poses from an explicit RNG.

Movable objects are placed in declaration order: either uniformly in their table region (x, y,
yaw ranges), rejecting poses whose footprint (an oriented rectangle around the collision
geometry, plus a margin) overlaps a fixture or an object already on the table; or on top of /
inside another object's named region. Heights come from the geometry, so objects start resting
(2 mm above their support) and the settle steps only absorb contact compliance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from gdbench.catalogue import ObjectModel
from gdbench.errors import PlacementError
from gdbench.sim.scene import TABLE_TOP_Z, yaw_quat

if TYPE_CHECKING:
    from gdbench.suites.spec import ObjectSpec

MARGIN = 0.008
DROP = 0.002
MAX_ATTEMPTS = 500


@dataclass(frozen=True)
class Footprint:
    """An oriented rectangle on the table (centre, half extents, yaw)."""

    cx: float
    cy: float
    hx: float
    hy: float
    yaw: float

    def axes(self) -> list[np.ndarray]:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return [np.array([c, s]), np.array([-s, c])]

    def overlaps(self, other: Footprint, margin: float = MARGIN) -> bool:
        d = np.array([other.cx - self.cx, other.cy - self.cy])
        a1, a2 = self.axes()
        b1, b2 = other.axes()
        for axis in (a1, a2, b1, b2):
            ra = (self.hx + margin / 2) * abs(a1 @ axis) + (self.hy + margin / 2) * abs(a2 @ axis)
            rb = (other.hx + margin / 2) * abs(b1 @ axis) + (other.hy + margin / 2) * abs(b2 @ axis)
            if abs(d @ axis) > ra + rb:
                return False
        return True


def footprint(model: ObjectModel, x: float, y: float, yaw: float) -> Footprint:
    xmin, xmax, ymin, ymax = model.xy_bounds
    ox, oy = (xmin + xmax) / 2, (ymin + ymax) / 2
    c, s = math.cos(yaw), math.sin(yaw)
    return Footprint(x + c * ox - s * oy, y + s * ox + c * oy, (xmax - xmin) / 2, (ymax - ymin) / 2, yaw)


def sample_poses(
    objects: tuple[ObjectSpec, ...], rng: np.random.Generator, restarts: int = 50
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """World (pos, wxyz quat) of every movable object; fixtures keep their fixed poses.

    When an object finds no free pose, the whole scene is drawn again (up to ``restarts`` times)
    so that early objects never box in later ones.
    """
    for _ in range(restarts - 1):
        try:
            return _sample_once(objects, rng, MAX_ATTEMPTS // 10)
        except PlacementError:
            continue
    return _sample_once(objects, rng, MAX_ATTEMPTS)


def _sample_once(
    objects: tuple[ObjectSpec, ...], rng: np.random.Generator, attempts: int
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    models = {o.name: o.model() for o in objects}
    frames: dict[str, tuple[np.ndarray, float]] = {}  # name -> (world centre, yaw)
    on_table: list[Footprint] = []
    for o in objects:
        if o.fixed_pose is not None:
            x, y, yaw = o.fixed_pose
            m = models[o.name]
            frames[o.name] = (np.array([x, y, TABLE_TOP_Z - m.bottom]), yaw)
            on_table.append(footprint(m, x, y, yaw))
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for o in objects:
        if o.fixed_pose is not None:
            continue
        assert o.placement is not None
        m = models[o.name]
        p = o.placement
        yaw = float(rng.uniform(*p.yaw)) if p.yaw[1] > p.yaw[0] else p.yaw[0]
        if p.on is not None:
            base, region_name = p.on.split(".", 1)
            bpos, byaw = frames[base]
            region = models[base].regions[region_name]
            c, s = math.cos(byaw), math.sin(byaw)
            rx, ry, rz = region.center
            floor = rz - region.half[2]
            pos = bpos + np.array([c * rx - s * ry, s * rx + c * ry, floor - m.bottom + DROP])
            yaw = byaw + yaw
        else:
            for _ in range(attempts):
                x = float(rng.uniform(*p.x))
                y = float(rng.uniform(*p.y))
                yaw = float(rng.uniform(*p.yaw)) if p.yaw[1] > p.yaw[0] else p.yaw[0]
                fp = footprint(m, x, y, yaw)
                if not any(fp.overlaps(other) for other in on_table):
                    break
            else:
                raise PlacementError(
                    f"no collision-free pose for {o.name!r} ({o.kind}) in x={p.x}, y={p.y} after "
                    f"{attempts} attempts; widen its region or move its neighbours"
                )
            on_table.append(fp)
            pos = np.array([x, y, TABLE_TOP_Z - m.bottom + DROP])
        frames[o.name] = (pos, yaw)
        out[o.name] = (pos, yaw_quat(yaw))
    return out
