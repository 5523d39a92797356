"""The table-top catalogue of the Spatial and Object scenes, built from primitives (no downloaded assets).

Bowls, a plate (with the table patches beside it), a ramekin, a cookie box, a basket, groceries
(cans, bottles, cartons), a flat stove and a wooden cabinet. The Goal and Long scenes' articulated
fixtures and objects are in :mod:`gdbench.catalogue.articulated`. Catalogue names are stable
identifiers used by suite files.
"""

from __future__ import annotations

from collections.abc import Callable

from gdbench.catalogue.model import (
    BLACK,
    RGBA,
    WHITE,
    WOOD,
    WOOD_DARK,
    Geom,
    Grasp,
    ObjectModel,
    Region,
    open_box,
    ring,
    shift,
)

# ---------------------------------------------------------------- catalogue



def _bowl(kind: str, r: float, h: float, t: float, desc: str) -> ObjectModel:
    geoms = [Geom("cylinder", (r - t / 2, t / 2), (0, 0, t / 2), BLACK)]
    geoms += ring(r - t / 2, t, h - t, t, BLACK)
    floor = Region((0, 0, -h / 2 + t), (r - t, r - t, 0))
    return ObjectModel(
        kind,
        shift(geoms, -h / 2),
        (r, r, h / 2),
        density=500.0,
        grasp=Grasp("rim", z=h - 0.012, radius=r - t / 2),
        regions={"top": floor,
                 "inside": Region((0, 0, -h / 2 + t + (h - t) / 2), ((r - t) * 0.8, (r - t) * 0.8, (h - t) / 2 + 0.02))},
        description=desc,
    )


def black_bowl() -> ObjectModel:
    return _bowl("black_bowl", 0.055, 0.045, 0.008, "black bowl, 11 cm across, grasped by its rim")


def large_black_bowl() -> ObjectModel:
    return _bowl("large_black_bowl", 0.068, 0.05, 0.006,
                 "large black bowl, 13.6 cm across (a cream cheese box fits inside), grasped by its rim")


def plate() -> ObjectModel:
    r, h = 0.085, 0.016
    geoms = [
        Geom("cylinder", (r, h / 2), (0, 0, 0), WHITE),
        Geom("cylinder", (r * 0.62, 0.0008), (0, 0, h / 2), (0.80, 0.82, 0.86, 1.0), collide=False),
    ]
    return ObjectModel(
        "plate",
        tuple(geoms),
        (r, r, h / 2),
        density=2500.0,
        regions={"top": Region((0, 0, h / 2), (r, r, 0))},
        description="white plate, 17 cm across",
    )


def plate_with_sides() -> ObjectModel:
    """The plate, plus table-level regions beside it (``right`` = -y, ``left`` = +y; see predicates)."""
    m = plate()
    h = m.half_size[2]
    side = {
        "right": Region((0, -0.16, -h), (0.06, 0.05, 0), table=True),
        "left": Region((0, 0.16, -h), (0.06, 0.05, 0), table=True),
    }
    return ObjectModel(m.kind, m.geoms, m.half_size, m.fixture, m.density, m.friction, m.grasp,
                       {**m.regions, **side}, m.description, m.parts)


def ramekin() -> ObjectModel:
    r, h, t = 0.035, 0.04, 0.006
    rgba: RGBA = (0.90, 0.85, 0.70, 1.0)
    geoms = [Geom("cylinder", (r - t / 2, t / 2), (0, 0, t / 2), rgba)] + ring(r - t / 2, t, h - t, t, rgba, n=12)
    return ObjectModel(
        "ramekin",
        shift(geoms, -h / 2),
        (r, r, h / 2),
        density=1500.0,
        regions={"top": Region((0, 0, h / 2), (r, r, 0))},
        description="cream ramekin, 7 cm across",
    )


def cookie_box() -> ObjectModel:
    hx, hy, hz = 0.075, 0.045, 0.025
    geoms = [
        Geom("box", (hx, hy, hz), (0, 0, 0), (0.80, 0.12, 0.10, 1.0)),
        Geom("box", (hx * 0.6, hy * 0.6, 0.0008), (0, 0, hz), (0.95, 0.80, 0.35, 1.0), collide=False),
    ]
    return ObjectModel(
        "cookie_box",
        tuple(geoms),
        (hx, hy, hz),
        density=600.0,
        regions={"top": Region((0, 0, hz), (hx, hy, 0))},
        description="red cookie box lying flat, 15 x 9 x 5 cm",
    )


def basket() -> ObjectModel:
    inner, wall, height, floor = (0.10, 0.08), 0.01, 0.07, 0.01
    hz = (floor + height) / 2
    rgba: RGBA = (0.72, 0.55, 0.32, 1.0)
    geoms = open_box(inner, wall, height, floor, -hz, rgba)
    return ObjectModel(
        "basket",
        tuple(geoms),
        (inner[0] + wall, inner[1] + wall, hz),
        density=900.0,
        regions={"inside": Region((0, 0, -hz + floor + height / 2), (inner[0], inner[1], height / 2 + 0.06))},
        description="woven basket, 22 x 18 cm, 8 cm deep",
    )


def stove_top(hx: float, hy: float, hz: float, burner_x: float) -> list[Geom]:
    """A dark stove slab with one burner (red ring, grey centre) drawn on top at ``burner_x``."""
    return [
        Geom("box", (hx, hy, hz), (0, 0, 0), (0.12, 0.12, 0.13, 1.0)),
        Geom("cylinder", (0.055, 0.001), (burner_x, 0.0, hz), (0.55, 0.12, 0.08, 1.0), collide=False),
        Geom("cylinder", (0.035, 0.0015), (burner_x, 0.0, hz), (0.20, 0.20, 0.22, 1.0), collide=False),
    ]


def flat_stove() -> ObjectModel:
    hx, hy, hz = 0.10, 0.10, 0.012
    geoms = [
        *stove_top(hx, hy, hz, burner_x=0.0),
        Geom("box", (0.012, 0.012, 0.008), (-hx + 0.015, hy - 0.02, hz + 0.008), (0.75, 0.75, 0.75, 1.0)),
    ]
    return ObjectModel(
        "flat_stove",
        tuple(geoms),
        (hx, hy, hz + 0.016),
        fixture=True,
        regions={"top": Region((0, 0, hz), (0.06, 0.06, 0)), "cook": Region((0, 0, hz), (0.06, 0.06, 0))},
        description="flat stove top with one burner",
    )


def wooden_cabinet() -> ObjectModel:
    """A small cabinet whose top drawer is pulled out towards the robot (-x)."""
    hx, hy, hz = 0.07, 0.11, 0.10
    drawer_floor_z = 0.135 - hz  # drawer floor, relative to the cabinet centre
    tray_inner = (0.105, 0.10)
    tray_x = -hx - tray_inner[0] - 0.01 + 0.02  # tray centre (overlaps the carcass front by 2 cm)
    geoms = [Geom("box", (hx, hy, hz), (0, 0, 0), WOOD)]
    # decorative lower drawer fronts
    for z in (-0.055, 0.01):
        geoms.append(Geom("box", (0.002, hy * 0.9, 0.028), (-hx - 0.002, 0, z), WOOD_DARK, collide=False))
    tray = open_box(tray_inner, 0.01, 0.04, 0.01, drawer_floor_z, WOOD_DARK)
    geoms += [Geom(g.type, g.size, (g.pos[0] + tray_x, g.pos[1], g.pos[2]), g.rgba) for g in tray]
    geoms.append(Geom("box", (0.006, 0.02, 0.008), (tray_x - tray_inner[0] - 0.016, 0, drawer_floor_z + 0.03), (0.8, 0.8, 0.8, 1.0)))
    return ObjectModel(
        "wooden_cabinet",
        tuple(geoms),
        (hx, hy, hz),
        fixture=True,
        regions={
            "top": Region((0, 0, hz), (hx, hy, 0)),
            "top_drawer": Region((tray_x, 0, drawer_floor_z + 0.01 + 0.02), (tray_inner[0], tray_inner[1], 0.02)),
        },
        description="wooden cabinet, its top drawer open towards the robot",
    )


# groceries: (kind, shape, dims, body colour, accent colour, description)
def _can(kind: str, r: float, h: float, body: RGBA, band: RGBA, desc: str) -> ObjectModel:
    geoms = (
        Geom("cylinder", (r, h / 2), (0, 0, 0), body),
        Geom("cylinder", (r + 0.0015, h * 0.22), (0, 0, 0.0), band, collide=False),
        Geom("cylinder", (r * 0.92, 0.002), (0, 0, h / 2), (0.78, 0.78, 0.80, 1.0), collide=False),
    )
    return ObjectModel(kind, geoms, (r, r, h / 2), density=500.0, grasp=Grasp("body", z=h * 0.6, axis=1),
                       regions={"top": Region((0, 0, h / 2), (r, r, 0))}, description=desc)


def _bottle(kind: str, r: float, h: float, body: RGBA, cap: RGBA, desc: str, square: bool = False) -> ObjectModel:
    body_h = h * 0.72
    neck_h = h - body_h
    z0 = -h / 2
    if square:
        main = Geom("box", (r, r * 0.8, body_h / 2), (0, 0, z0 + body_h / 2), body)
    else:
        main = Geom("cylinder", (r, body_h / 2), (0, 0, z0 + body_h / 2), body)
    geoms = (
        main,
        Geom("cylinder", (r * 0.55, neck_h * 0.3), (0, 0, z0 + body_h + neck_h * 0.3), body),
        Geom("cylinder", (r * 0.5, neck_h * 0.2), (0, 0, z0 + body_h + neck_h * 0.8), cap),
    )
    return ObjectModel(kind, geoms, (r, r, h / 2), density=450.0, grasp=Grasp("body", z=body_h * 0.7, axis=1),
                       description=desc)


def _box(kind: str, hx: float, hy: float, hz: float, body: RGBA, accent: RGBA, desc: str) -> ObjectModel:
    geoms = (
        Geom("box", (hx, hy, hz), (0, 0, 0), body),
        Geom("box", (hx * 0.7, hy + 0.0008, hz * 0.45), (0, 0, 0), accent, collide=False),
    )
    return ObjectModel(kind, geoms, (hx, hy, hz), density=450.0, grasp=Grasp("body", z=hz * 1.3, axis=1),
                       regions={"top": Region((0, 0, hz), (hx, hy, 0))}, description=desc)


def _carton(kind: str, hw: float, hz: float, body: RGBA, top: RGBA, desc: str) -> ObjectModel:
    geoms = (
        Geom("box", (hw, hw, hz), (0, 0, 0), body),
        Geom("box", (hw, hw * 0.15, 0.012), (0, 0, hz + 0.012), top),
        Geom("box", (hw + 0.0008, hw * 0.6, hz * 0.3), (0, 0, hz * 0.2), top, collide=False),
    )
    return ObjectModel(kind, geoms, (hw, hw, hz + 0.012), density=350.0,
                       grasp=Grasp("body", z=2 * hz * 0.8, axis=1), description=desc)


_GROCERIES: dict[str, Callable[[], ObjectModel]] = {
    "alphabet_soup": lambda: _can("alphabet_soup", 0.033, 0.085, (0.85, 0.15, 0.12, 1.0), (0.95, 0.95, 0.92, 1.0),
                                  "red and white soup can"),
    "tomato_sauce": lambda: _can("tomato_sauce", 0.028, 0.065, (0.70, 0.05, 0.05, 1.0), (0.20, 0.60, 0.20, 1.0),
                                 "short dark-red can with a green band"),
    "bbq_sauce": lambda: _bottle("bbq_sauce", 0.027, 0.12, (0.35, 0.16, 0.06, 1.0), (0.10, 0.10, 0.10, 1.0),
                                 "square brown sauce bottle", square=True),
    "ketchup": lambda: _bottle("ketchup", 0.026, 0.13, (0.90, 0.10, 0.08, 1.0), (0.95, 0.95, 0.95, 1.0),
                               "round red bottle, white cap"),
    "salad_dressing": lambda: _bottle("salad_dressing", 0.022, 0.14, (0.85, 0.85, 0.55, 1.0), (0.15, 0.50, 0.15, 1.0),
                                      "slim pale-yellow bottle, green cap"),
    "butter": lambda: _box("butter", 0.05, 0.024, 0.018, (0.98, 0.90, 0.35, 1.0), (0.95, 0.95, 0.95, 1.0),
                           "long flat yellow butter pack"),
    "cream_cheese": lambda: _box("cream_cheese", 0.045, 0.03, 0.02, (0.75, 0.80, 0.88, 1.0), (0.10, 0.25, 0.60, 1.0),
                                 "flat silver-blue cream cheese box"),
    "chocolate_pudding": lambda: _box("chocolate_pudding", 0.035, 0.028, 0.03, (0.38, 0.20, 0.10, 1.0),
                                      (0.95, 0.55, 0.10, 1.0), "small brown box with an orange band"),
    "milk": lambda: _carton("milk", 0.03, 0.06, (0.97, 0.97, 0.97, 1.0), (0.15, 0.35, 0.85, 1.0),
                            "white milk carton, blue top"),
    "orange_juice": lambda: _carton("orange_juice", 0.03, 0.06, (0.98, 0.55, 0.05, 1.0), (0.20, 0.65, 0.15, 1.0),
                                    "orange juice carton, green top"),
}


# the objects and fixtures of the Spatial and Object scenes, by the stable names suite files use
TABLETOP: dict[str, Callable[[], ObjectModel]] = {
    "black_bowl": black_bowl,
    "large_black_bowl": large_black_bowl,
    "plate": plate_with_sides,  # the plate and the table patches beside it
    "ramekin": ramekin,
    "cookie_box": cookie_box,
    "basket": basket,
    "flat_stove": flat_stove,
    "wooden_cabinet": wooden_cabinet,
    **_GROCERIES,
}
