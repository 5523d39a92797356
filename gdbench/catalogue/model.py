"""The data model of procedural objects and fixtures: primitive geoms, grasps, regions, moving parts.

Every object is an :class:`ObjectModel`: primitive geoms in the object's own frame (origin at the
centre of its bounding box), its bounding half-size, and the geometry facts predicates and
scripted experts need (grasp, support surface, container interior, moving parts). This is data:
nothing here imports a simulator; :mod:`gdbench.sim.builder` turns a model into MJCF.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

RGBA = tuple[float, float, float, float]


@dataclass(frozen=True)
class Geom:
    """One primitive: ``type`` is a MuJoCo geom type, ``size`` its MuJoCo size, ``pos``/``yaw`` in the object frame."""

    type: str
    size: tuple[float, ...]
    pos: tuple[float, float, float]
    rgba: RGBA
    yaw: float = 0.0
    collide: bool = True


@dataclass(frozen=True)
class Grasp:
    """How a top-down parallel-jaw grasp takes the object.

    ``kind="rim"``: pinch a vertical wall at ``radius`` from the centre (bowls, cups).
    ``kind="body"``: close across the body; ``axis`` is the object-frame axis (0=x, 1=y) the
    fingers close along; ``z`` is the grasp height above the object's bottom.
    """

    kind: str
    z: float
    axis: int = 1
    radius: float = 0.0


@dataclass(frozen=True)
class Region:
    """A named box region in an object's frame: ``center`` and ``half`` size; surfaces have ``half[2] == 0``.

    ``table=True`` marks a patch of the table beside the object (the stove's front, the right of a
    plate): something is ``On`` it when it rests on the table with its centre inside the patch.
    """

    center: tuple[float, float, float]
    half: tuple[float, float, float]
    table: bool = False


@dataclass(frozen=True)
class Part:
    """A moving part of a fixture: a child body on one slide or hinge joint.

    ``pos`` is the part's origin in the object frame, ``geoms`` and ``regions`` are in the part's
    frame, ``axis`` is the joint axis (object frame), ``limits`` the joint range; the part is
    *closed* at ``closed`` and fully *open* at ``opened`` (either end of the range). ``handle`` is
    where a hand takes it (part frame); ``handle_axis`` (0=x, 1=y) is the handle's long axis.
    """

    name: str
    joint: str  # "slide" | "hinge"
    pos: tuple[float, float, float]
    axis: tuple[float, float, float]
    limits: tuple[float, float]
    closed: float
    opened: float
    geoms: tuple[Geom, ...]
    handle: tuple[float, float, float]
    handle_axis: int = 1
    damping: float = 2.0
    frictionloss: float = 0.5
    regions: dict[str, Region] = field(default_factory=dict)
    # RoboCasa-style absolute thresholds: the joint positions at which the part counts as on (a stove
    # knob between 0.35 and 2 pi - 0.35 rad, a faucet handle between 0.40 and pi); None: past half travel
    on_range: tuple[float, float] | None = None
    stiffness: float = 0.0  # a spring pulling the joint back to ``closed`` (push buttons)
    # a push button's effect: when pressed past half its travel, the part named here is set to this
    # joint position (a latched power state, e.g. ("power", 0.01) for start and ("power", 0.0) for stop)
    sets: tuple[str, float] | None = None
    mass: float = 0.0  # explicit mass for a part without collision geometry (a power indicator)

    def openness(self, q: float) -> float:
        """Joint value mapped to 0 (closed) .. 1 (open)."""
        return (q - self.closed) / (self.opened - self.closed)


@dataclass(frozen=True)
class ObjectModel:
    """Geometry and semantics of one catalogue entry."""

    kind: str
    geoms: tuple[Geom, ...]
    half_size: tuple[float, float, float]
    fixture: bool = False
    density: float = 400.0
    friction: float = 1.0
    grasp: Grasp | None = None
    # named regions (``top`` = support surface, ``inside`` = container interior, ...)
    regions: dict[str, Region] = field(default_factory=dict)
    description: str = ""
    parts: tuple[Part, ...] = ()

    def part(self, name: str) -> Part:
        for p in self.parts:
            if p.name == name:
                return p
        raise KeyError(name)

    def goal_region(self, name: str, predicate: str) -> tuple[str | None, Region]:
        """The region a goal names: an own region, or a moving part's ``inside`` (for ``In``) /
        ``top`` (for ``On``); returns (part name or None, region). KeyError if there is none."""
        if name in self.regions:
            return None, self.regions[name]
        wanted = "inside" if predicate == "In" else "top"
        for p in self.parts:
            if p.name == name and wanted in p.regions:
                return p.name, p.regions[wanted]
        raise KeyError(name)

    def goal_region_names(self, predicate: str) -> list[str]:
        """Every region name :meth:`goal_region` accepts for ``predicate``."""
        wanted = "inside" if predicate == "In" else "top"
        return [*self.regions, *(p.name for p in self.parts if wanted in p.regions)]

    @property
    def round(self) -> bool:
        """Whether the collision geometry is a stack of cylinders on the z axis (a can, a bottle):
        a parallel grasp across it works from any direction."""
        return all(g.type == "cylinder" and g.pos[0] == 0 and g.pos[1] == 0 for g in self.geoms if g.collide)

    @property
    def bottom(self) -> float:
        """Lowest point of the collision geometry, in the object frame (negative)."""
        return min(g.pos[2] - _z_extent(g) for g in self.geoms if g.collide)

    @property
    def xy_bounds(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) of the collision geometry in the object frame."""
        xs: list[float] = []
        ys: list[float] = []
        for g in self.geoms:
            if not g.collide:
                continue
            if g.type == "box":
                c, s = abs(math.cos(g.yaw)), abs(math.sin(g.yaw))
                ex, ey = c * g.size[0] + s * g.size[1], s * g.size[0] + c * g.size[1]
            else:
                ex = ey = g.size[0]
            xs += [g.pos[0] - ex, g.pos[0] + ex]
            ys += [g.pos[1] - ey, g.pos[1] + ey]
        return min(xs), max(xs), min(ys), max(ys)

    @property
    def top(self) -> float:
        """Highest point of the collision geometry, in the object frame."""
        return max(g.pos[2] + _z_extent(g) for g in self.geoms if g.collide)


def _z_extent(g: Geom) -> float:
    if g.type == "box":
        return g.size[2]
    if g.type in ("cylinder", "capsule"):
        return g.size[1] + (g.size[0] if g.type == "capsule" else 0.0)
    return g.size[0]


# ---------------------------------------------------------------- primitive builders


def ring(radius: float, thickness: float, height: float, z0: float, rgba: RGBA, n: int = 16) -> list[Geom]:
    """A vertical cylindrical wall made of ``n`` boxes; ``z0`` is the wall's bottom."""
    half_tan = radius * math.tan(math.pi / n) * 1.08
    out = []
    for i in range(n):
        a = 2 * math.pi * i / n
        out.append(
            Geom(
                "box",
                (thickness / 2, half_tan, height / 2),
                (radius * math.cos(a), radius * math.sin(a), z0 + height / 2),
                rgba,
                yaw=a,
            )
        )
    return out


def open_box(
    inner: tuple[float, float], wall: float, height: float, floor: float, z0: float, rgba: RGBA
) -> list[Geom]:
    """A tray: floor plus four walls; ``inner`` are interior half-sizes, ``z0`` the floor's bottom."""
    ix, iy = inner
    wz = z0 + floor + height / 2
    return [
        Geom("box", (ix + wall, iy + wall, floor / 2), (0, 0, z0 + floor / 2), rgba),
        Geom("box", (wall / 2, iy + wall, height / 2), (ix + wall / 2, 0, wz), rgba),
        Geom("box", (wall / 2, iy + wall, height / 2), (-ix - wall / 2, 0, wz), rgba),
        Geom("box", (ix, wall / 2, height / 2), (0, iy + wall / 2, wz), rgba),
        Geom("box", (ix, wall / 2, height / 2), (0, -iy - wall / 2, wz), rgba),
    ]


def shift(geoms: list[Geom], dz: float) -> tuple[Geom, ...]:
    return tuple(Geom(g.type, g.size, (g.pos[0], g.pos[1], g.pos[2] + dz), g.rgba, g.yaw, g.collide) for g in geoms)



BLACK: RGBA = (0.06, 0.06, 0.07, 1.0)
WHITE: RGBA = (0.93, 0.93, 0.90, 1.0)
WOOD: RGBA = (0.55, 0.36, 0.20, 1.0)
WOOD_DARK: RGBA = (0.40, 0.25, 0.13, 1.0)
