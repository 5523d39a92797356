"""RoboCasa-style kitchen fixtures and objects, procedural like the rest of the library.

Every fixture stands on the counter (origin at the centre of its bounding box) and opens towards
the robot (-x): counter-top cabinets with one or two hinged doors, a drawer chest, a sink basin
with a lever faucet (handle joint: water on/off) and a turnable spout, a four-burner cooktop with
a knob per burner, a microwave with a hinged door and start/stop push buttons, a coffee machine
with a push button and a mug spot under its spout. Push buttons are spring-loaded slides; pressing
one past half its travel latches the appliance's ``power`` part (a lamp that slides out of the
panel), so the on/off state is part of the simulation state. Fixture colours use a small palette
(:data:`CABINET`, :data:`CABINET_DOOR`, :data:`HANDLE`) that a kitchen style recolours.

Objects: fruit and vegetables (round bodies that stand, taken across from any side), mugs,
and the library's cans and boxes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from gdbench.catalogue.articulated import microwave, mug
from gdbench.catalogue.model import RGBA, WHITE, Geom, Grasp, ObjectModel, Part, Region, open_box, ring, shift

RGB = tuple[float, float, float]


@dataclass(frozen=True)
class KitchenStyle:
    """Colours and textures of a kitchen: counter top, cabinet fronts, handles, floor (a two-colour
    procedural texture, MuJoCo's ``builtin`` checker/gradient), walls. ``palette`` maps a fixture
    colour (an RGBA of the fixture library) to this style's colour, so fixtures take the style too."""

    name: str
    counter: RGB
    cabinet: RGB
    handle: RGB
    floor: tuple[RGB, RGB]
    floor_builtin: str = "checker"
    wall: RGB = (0.85, 0.85, 0.82)
    palette: dict[tuple[float, float, float, float], tuple[float, float, float, float]] = field(default_factory=dict)


CABINET: RGBA = (0.62, 0.45, 0.30, 1.0)
CABINET_DOOR: RGBA = (0.58, 0.42, 0.28, 1.0)
HANDLE: RGBA = (0.76, 0.76, 0.79, 1.0)
STEEL: RGBA = (0.70, 0.71, 0.73, 1.0)
APPLIANCE: RGBA = (0.18, 0.18, 0.20, 1.0)
LAMP: RGBA = (0.15, 0.95, 0.25, 1.0)
# the counter patch beside a fixture where things are put down (``On(obj, fixture.counter)``): 14 x 16 cm,
# 12 cm to the fixture's left (+y), level with its bottom
COUNTER_HALF = (0.07, 0.08, 0.0)


def _counter_patch(hx: float, hy: float, hz: float, x: float = 0.0, side: float = 1.0) -> Region:
    return Region((x, side * (hy + 0.13), -hz), COUNTER_HALF, table=True)


def _door(name: str, width: float, height: float, hinge_y: float, side: float, hx: float) -> Part:
    """A door on a vertical hinge at the cabinet's front edge ``hinge_y``, running towards ``side``
    (+1: towards +y, so it swings out about +z; -1: about -z); handle bar near the free edge."""
    t = 0.018
    # the bar stands 4.5 cm off the door: a hand pinching its top from above (6.4 cm thick across its
    # fingers' closing) clears the door's face
    off = 0.045
    geoms = (
        Geom("box", (t / 2, width / 2, height / 2), (-t / 2, side * width / 2, 0), CABINET_DOOR),
        Geom("box", (0.001, width / 2 - 0.025, height / 2 - 0.03), (-t - 0.001, side * width / 2, 0),
             CABINET, collide=False),
        Geom("box", (0.008, 0.008, 0.07), (-t - off, side * (width - 0.035), 0.0), HANDLE),
        Geom("box", (off / 2, 0.005, 0.005), (-t - off / 2, side * (width - 0.035), 0.05), HANDLE),
        Geom("box", (off / 2, 0.005, 0.005), (-t - off / 2, side * (width - 0.035), -0.05), HANDLE),
    )
    return Part(name=name, joint="hinge", pos=(-hx - 0.002, hinge_y, 0.0), axis=(0.0, 0.0, side),
                limits=(0.0, 1.8), closed=0.0, opened=1.6, geoms=geoms,
                handle=(-t - off, side * (width - 0.035), 0.0), handle_axis=1, damping=0.3, frictionloss=0.05)


def _carcass(hx: float, hy: float, hz: float, t: float) -> list[Geom]:
    """A box open at the front (-x): back, top, bottom and two sides of thickness ``t``."""
    return [
        Geom("box", (t / 2, hy, hz), (hx - t / 2, 0, 0), CABINET),
        Geom("box", (hx, hy, t / 2), (0, 0, hz - t / 2), CABINET),
        Geom("box", (hx, hy, t / 2), (0, 0, -hz + t / 2), CABINET),
        Geom("box", (hx, t / 2, hz), (0, hy - t / 2, 0), CABINET),
        Geom("box", (hx, t / 2, hz), (0, -hy + t / 2, 0), CABINET),
    ]


def _cabinet(kind: str, hy: float, doors: int, desc: str) -> ObjectModel:
    """A counter-top cabinet (34 cm deep, 42 cm tall) with a shelf-less cavity opening towards -x."""
    hx, hz, t = 0.17, 0.21, 0.015
    geoms = _carcass(hx, hy, hz, t)
    if doors == 1:
        parts: tuple[Part, ...] = (_door("door", 2 * hy, 2 * hz, -hy, 1.0, hx),)
    else:
        parts = (_door("left_door", hy, 2 * hz, hy, -1.0, hx), _door("right_door", hy, 2 * hz, -hy, 1.0, hx))
    inside = Region((-t / 2, 0, 0), (hx - t / 2, hy - t, hz - t))
    return ObjectModel(kind, tuple(geoms), (hx, hy, hz), fixture=True,
                       regions={"inside": inside, "top": Region((0, 0, hz), (hx, hy, 0)),
                                "counter": _counter_patch(hx, hy, hz, x=-0.06)},
                       description=desc, parts=parts)


def single_door_cabinet() -> ObjectModel:
    return _cabinet("single_door_cabinet", 0.17, 1, "counter-top cabinet, 34 cm wide, one door hinged on its right")


def double_door_cabinet() -> ObjectModel:
    return _cabinet("double_door_cabinet", 0.26, 2, "counter-top cabinet, 52 cm wide, two doors opening from the middle")


def drawer_chest() -> ObjectModel:
    """A counter-top chest with one wide drawer (18 cm travel) above a fixed panel."""
    hx, hy, hz, t = 0.17, 0.20, 0.11, 0.012
    geoms = _carcass(hx, hy, hz, t)
    ix, iy, wall, height, floor = hx - 0.03, hy - 0.03, 0.008, 0.09, 0.008
    tray = open_box((ix, iy), wall, height, floor, -height / 2 - floor, CABINET_DOOR)
    front_x = -ix - wall - 0.008
    front = Geom("box", (0.008, hy - 0.016, hz - 0.02), (front_x + 0.004, 0, 0.0), CABINET_DOOR)
    hxh = front_x - 0.004 - 0.022
    handle = (Geom("box", (0.008, 0.07, 0.008), (hxh, 0, 0.02), HANDLE),
              Geom("box", (0.012, 0.006, 0.006), (hxh + 0.016, 0.062, 0.02), HANDLE),
              Geom("box", (0.012, 0.006, 0.006), (hxh + 0.016, -0.062, 0.02), HANDLE))
    # 18 cm of travel: the PandaOmron's hand, level and pointing into the chest, cannot be drawn in
    # closer than about 34 cm in front of its base, which a 26 cm pull would need (base jitter included).
    # It runs stiff (4 N of dry friction, a loaded drawer's): a hand brushing its front does not shut it
    drawer = Part(name="drawer", joint="slide", pos=(-0.012, 0.0, 0.0), axis=(-1.0, 0.0, 0.0), limits=(0.0, 0.18),
                  closed=0.0, opened=0.18, geoms=(*tray, front, *handle), handle=(hxh, 0.0, 0.02), handle_axis=1,
                  damping=2.0, frictionloss=4.0,
                  regions={"inside": Region((0, 0, 0.0), (ix, iy, height / 2 + 0.02))})
    return ObjectModel("drawer_chest", tuple(geoms), (hx, hy, hz), fixture=True,
                       regions={"top": Region((0, 0, hz), (hx, hy, 0))},
                       description="counter-top chest with one wide drawer that pulls out 18 cm towards the robot",
                       parts=(drawer,))


def kitchen_sink() -> ObjectModel:
    """A steel basin (36 x 48 cm, 14 cm deep) with a faucet behind it.

    ``spout``: the arm over the basin on a vertical hinge (0 = straight over the basin; turned to
    the robot's right is positive). ``handle``: a lever beside the spout on a horizontal hinge,
    15 cm to the spout's left and 4 cm in front of it (a hand pinching it from above stays clear of
    the spout, and reaches it when it is up); lifting it turns the water on (on between 0.40 and pi rad, RoboCasa's threshold).
    """
    hx, hy, hz = 0.22, 0.24, 0.17  # bounding box including the faucet column
    basin_x, bhx, depth, t = -0.05, 0.17, 0.14, 0.015
    z0 = -hz
    walls = open_box((bhx - t, hy - t), t, depth - t, t, z0, STEEL)
    col_x = 0.17
    geoms = [*walls,
             Geom("cylinder", (0.025, 0.13), (col_x, 0, z0 + 0.13), STEEL, collide=False),
             Geom("box", (0.05, 0.09, 0.01), (col_x, 0, z0 + 0.01), STEEL)]
    spout = Part(
        name="spout", joint="hinge", pos=(col_x, 0.0, z0 + 0.28), axis=(0.0, 0.0, 1.0), limits=(-1.6, 1.6),
        closed=0.0, opened=1.2,
        geoms=(Geom("cylinder", (0.02, 0.02), (0, 0, 0), STEEL),
               Geom("box", (0.08, 0.012, 0.012), (-0.08, 0, 0), STEEL),
               Geom("cylinder", (0.014, 0.025), (-0.155, 0, -0.025), STEEL)),
        handle=(-0.15, 0.0, 0.0), handle_axis=0, damping=0.2, frictionloss=0.05, on_range=(0.6, 1.6),
    )
    handle = Part(
        name="handle", joint="hinge", pos=(col_x - 0.04, 0.15, z0 + 0.20), axis=(0.0, 1.0, 0.0), limits=(0.0, 1.4),
        closed=0.0, opened=0.9,
        geoms=(Geom("cylinder", (0.018, 0.02), (0, 0, 0), STEEL),
               Geom("box", (0.055, 0.009, 0.009), (-0.06, 0, 0.0), (0.85, 0.85, 0.88, 1.0))),
        handle=(-0.10, 0.0, 0.0), handle_axis=0, damping=0.2, frictionloss=0.1, on_range=(0.40, math.pi),
    )
    return ObjectModel(
        "kitchen_sink", tuple(geoms), (hx, hy, hz), fixture=True,
        regions={"basin": Region((basin_x, 0, z0 + t + 0.05), (bhx - t - 0.02, hy - t - 0.02, 0.06)),
                 "counter": _counter_patch(hx, hy, hz, x=-0.08)},
        description="steel sink basin with a lever faucet (lift the lever for water) and a spout that turns",
        parts=(spout, handle),
    )


BURNERS = {"front_left": (-0.07, 0.13), "front_right": (-0.07, -0.13), "back_left": (0.12, 0.13),
           "back_right": (0.12, -0.13)}


def cooktop() -> ObjectModel:
    """A four-burner cooktop (48 x 56 cm) with a knob per burner along its front edge.

    Knob ``knob_<burner>`` turns about the vertical; the burner is on between 0.35 and
    2 pi - 0.35 rad (RoboCasa's threshold). Regions ``<burner>`` are the burners' grates.
    """
    hx, hy, hz = 0.24, 0.28, 0.06
    slab_z = -hz + 0.02
    geoms = [Geom("box", (hx, hy, 0.02), (0, 0, slab_z), (0.08, 0.08, 0.09, 1.0))]
    regions: dict[str, Region] = {}
    parts = []
    knob_y = {"front_left": 0.20, "back_left": 0.07, "back_right": -0.07, "front_right": -0.20}
    for name, (x, y) in BURNERS.items():
        geoms += [Geom("cylinder", (0.075, 0.004), (x, y, slab_z + 0.024), (0.55, 0.10, 0.08, 1.0), collide=False),
                  Geom("cylinder", (0.05, 0.006), (x, y, slab_z + 0.026), (0.20, 0.20, 0.22, 1.0))]
        regions[name] = Region((x, y, slab_z + 0.032), (0.06, 0.06, 0.0))
        parts.append(Part(
            name=f"knob_{name}", joint="hinge", pos=(-hx + 0.04, knob_y[name], slab_z + 0.02), axis=(0.0, 0.0, 1.0),
            limits=(0.0, 2 * math.pi - 0.1), closed=0.0, opened=math.pi / 2,
            geoms=(Geom("cylinder", (0.016, 0.006), (0, 0, 0.006), (0.75, 0.75, 0.75, 1.0)),
                   Geom("box", (0.022, 0.006, 0.012), (0, 0, 0.024), (0.85, 0.10, 0.10, 1.0))),
            handle=(0.0, 0.0, 0.028), handle_axis=0, damping=0.05, frictionloss=0.02,
            on_range=(0.35, 2 * math.pi - 0.35),
        ))
    regions["counter"] = _counter_patch(hx, hy, hz, x=-0.08)
    return ObjectModel("cooktop", tuple(geoms), (hx, hy, hz), fixture=True, regions=regions,
                       description="four-burner cooktop with a knob per burner (turn a knob past 20 degrees for on)",
                       parts=tuple(parts))


def _button(name: str, pos: tuple[float, float, float], axis: tuple[float, float, float], sets: tuple[str, float],
            rgba: RGBA, size: tuple[float, float, float]) -> Part:
    """A spring-loaded push button pressed along ``axis`` (1 cm travel), ``pos`` its centre when it
    rests on its panel. The cap stands 1.1 cm proud of the panel on a stem drawn only (a cap
    touching the panel would be held by that contact and never travel)."""
    gap = 0.011
    depth = abs(sum(a * h for a, h in zip(axis, size)))
    pos = tuple(p - gap * a for p, a in zip(pos, axis))
    stem_size = tuple(h * 0.6 if abs(a) < 0.5 else gap / 2 for a, h in zip(axis, size))
    stem_pos = tuple((depth + gap / 2) * a for a in axis)
    return Part(name=name, joint="slide", pos=pos, axis=axis, limits=(0.0, 0.01), closed=0.0, opened=0.01,
                geoms=(Geom("box", size, (0, 0, 0), rgba), Geom("box", stem_size, stem_pos, rgba, collide=False)),
                handle=(0.0, 0.0, 0.0), handle_axis=1,
                damping=1.0, frictionloss=0.1, stiffness=300.0, sets=sets)


def _power(pos: tuple[float, float, float], axis: tuple[float, float, float]) -> Part:
    """The latched power state: a lamp sliding 1 cm out of the panel when the appliance is on."""
    return Part(name="power", joint="slide", pos=pos, axis=axis, limits=(0.0, 0.01), closed=0.0, opened=0.01,
                geoms=(Geom("box", (0.008, 0.008, 0.008), (0, 0, 0), LAMP, collide=False),), handle=(0.0, 0.0, 0.0),
                damping=50.0, frictionloss=5.0, mass=0.01)


def kitchen_microwave() -> ObjectModel:
    """The library's microwave with a control panel on its left (+y): start (upper, green) and stop
    (lower, red) buttons pressed towards +x, and a power lamp above them; its door hinges on the
    left (the panel's side)."""
    m = microwave()
    hx, hy, hz = m.half_size
    pw = 0.05  # panel half width
    panel_y = hy + pw
    geoms = [*m.geoms, Geom("box", (hx, pw, hz), (0, panel_y, 0), APPLIANCE)]
    fx = -hx - 0.006
    # the door mirrored to hinge on the left (the panel's side): opened, it stands clear of the counter
    # patch on the microwave's right, so things can be carried from there into the cavity
    door = next(p for p in m.parts if p.name == "door")
    door = Part(door.name, door.joint, (door.pos[0] - 0.005, -door.pos[1], door.pos[2]),
                (door.axis[0], door.axis[1], -door.axis[2]), door.limits, door.closed, door.opened,
                tuple(Geom(g.type, g.size, (g.pos[0], -g.pos[1], g.pos[2]), g.rgba, g.yaw, g.collide) for g in door.geoms),
                (door.handle[0], -door.handle[1], door.handle[2]), door.handle_axis, door.damping, door.frictionloss,
                door.regions, door.on_range, door.stiffness, door.sets, door.mass)
    # the buttons sit towards the panel's outer edge: a hand pressing them from above (20 cm wide
    # along its fingers' closing) stays clear of the door's handle bar
    by = panel_y + 0.025
    parts = (*(door if p.name == "door" else p for p in m.parts),
             _button("start_button", (fx, by, 0.04), (1.0, 0.0, 0.0), ("power", 0.01), (0.1, 0.7, 0.2, 1.0),
                     (0.006, 0.022, 0.018)),
             _button("stop_button", (fx, by, -0.06), (1.0, 0.0, 0.0), ("power", 0.0), (0.8, 0.15, 0.1, 1.0),
                     (0.006, 0.022, 0.018)),
             _power((-hx + 0.004, panel_y, 0.14), (-1.0, 0.0, 0.0)))
    # the bounding box grows to the panel's side: shift every frame so the origin stays at its centre
    dy = pw
    geoms = [Geom(g.type, g.size, (g.pos[0], g.pos[1] - dy, g.pos[2]), g.rgba, g.yaw, g.collide) for g in geoms]
    parts = tuple(Part(p.name, p.joint, (p.pos[0], p.pos[1] - dy, p.pos[2]), p.axis, p.limits, p.closed, p.opened,
                       p.geoms, p.handle, p.handle_axis, p.damping, p.frictionloss, p.regions, p.on_range,
                       p.stiffness, p.sets, p.mass) for p in parts)
    regions = {k: Region((r.center[0], r.center[1] - dy, r.center[2]), r.half, r.table) for k, r in m.regions.items()}
    # a little forward of the others: a hand taking things from it stays clear of the microwave's side
    regions["counter"] = _counter_patch(hx, hy + pw, hz, x=-0.11, side=-1.0)
    return ObjectModel("kitchen_microwave", tuple(geoms), (hx, hy + pw, hz), fixture=True, regions=regions,
                       description="microwave with a door hinged on its left and start/stop buttons on its left panel",
                       parts=parts)


def coffee_machine() -> ObjectModel:
    """An espresso machine: a body at the back, a spout arm 27 cm above the drip tray (the ``spot``
    where a mug goes), a button on the body's front beside the arm, pressed towards the back, and
    a power lamp on the front."""
    hx, hy, hz = 0.16, 0.12, 0.21
    body_x = 0.08
    geoms = [
        Geom("box", (0.08, hy, hz), (body_x, 0, 0), APPLIANCE),
        Geom("box", (0.08, hy, 0.008), (-0.08, 0, -hz + 0.008), (0.3, 0.3, 0.32, 1.0)),  # drip tray
        # the spout arm reaches over the back half of the mug spot only, the nozzle 2 cm behind its
        # centre: a hand pinching the front of a mug's rim there keeps its wrist clear of the arm
        Geom("box", (0.03, 0.025, 0.02), (-0.03, 0, hz - 0.06), APPLIANCE),  # spout arm
        Geom("cylinder", (0.012, 0.02), (-0.05, 0, hz - 0.1), STEEL),
    ]
    # the button is on the body's front above the spout arm, beside it (pressed towards the back):
    # on the top, 24 cm behind the counter's edge and 43 cm up, it would be out of the arm's reach
    parts = (
        _button("button", (-0.006, 0.08, hz - 0.03), (1.0, 0.0, 0.0), ("power", 0.01), (0.85, 0.55, 0.1, 1.0),
                (0.006, 0.022, 0.018)),
        _power((0.0 - 0.004, -0.07, 0.06), (-1.0, 0.0, 0.0)),
    )
    return ObjectModel(
        "coffee_machine", tuple(geoms), (hx, hy, hz), fixture=True,
        regions={"spot": Region((-0.07, 0, -hz + 0.016), (0.03, 0.03, 0.0)),
                 "counter": _counter_patch(hx, hy, hz, x=-0.08)},
        description="espresso machine: mug spot under the spout, a start button on its front beside the spout arm",
        parts=parts,
    )


# ---------------------------------------------------------------- objects


def _produce(kind: str, r: float, h: float, rgba: RGBA, desc: str, cap: RGBA = (0.25, 0.45, 0.12, 1.0)) -> ObjectModel:
    """A round fruit or vegetable: a squat cylinder (it stands, it does not roll), a sphere skin drawn over it."""
    geoms = (Geom("cylinder", (r, h / 2), (0, 0, 0), rgba),
             Geom("sphere", (r * 1.06,), (0, 0, 0.0), rgba, collide=False),
             Geom("cylinder", (0.004, 0.008), (0, 0, h / 2 + 0.004), cap, collide=False))
    return ObjectModel(kind, geoms, (r, r, h / 2), density=600.0, friction=1.2,
                       grasp=Grasp("body", z=h * 0.5, axis=1), description=desc)


def _mug_kind(kind: str, body: RGBA, band: RGBA, desc: str) -> Callable[[], ObjectModel]:
    return lambda: mug(kind, body, band, desc)


def saucepan() -> ObjectModel:
    """A short steel pan (16 cm across, 7 cm tall), pinched by its rim."""
    r, h, t = 0.07, 0.07, 0.006
    geoms = [Geom("cylinder", (r - t / 2, t / 2), (0, 0, t / 2), STEEL)]
    geoms += ring(r - t / 2, t, h - t, t, STEEL, n=18)
    return ObjectModel("saucepan", shift(geoms, -h / 2), (r, r, h / 2), density=500.0,
                       grasp=Grasp("rim", z=h - 0.012, radius=r - t / 2),
                       regions={"top": Region((0, 0, -h / 2 + t), (r - t, r - t, 0))},
                       description="short steel saucepan, 14 cm across")


KITCHEN: dict[str, Callable[[], ObjectModel]] = {
    "single_door_cabinet": single_door_cabinet,
    "double_door_cabinet": double_door_cabinet,
    "drawer_chest": drawer_chest,
    "kitchen_sink": kitchen_sink,
    "cooktop": cooktop,
    "kitchen_microwave": kitchen_microwave,
    "coffee_machine": coffee_machine,
    "apple": lambda: _produce("apple", 0.034, 0.06, (0.80, 0.08, 0.08, 1.0), "red apple"),
    "orange": lambda: _produce("orange", 0.036, 0.062, (0.98, 0.55, 0.06, 1.0), "orange"),
    "lemon": lambda: _produce("lemon", 0.030, 0.05, (0.98, 0.90, 0.20, 1.0), "lemon"),
    "peach": lambda: _produce("peach", 0.033, 0.058, (0.98, 0.65, 0.45, 1.0), "peach"),
    "tomato": lambda: _produce("tomato", 0.032, 0.05, (0.90, 0.15, 0.10, 1.0), "tomato"),
    "onion": lambda: _produce("onion", 0.034, 0.055, (0.85, 0.75, 0.55, 1.0), "onion", cap=(0.6, 0.5, 0.3, 1.0)),
    "bell_pepper": lambda: _produce("bell_pepper", 0.036, 0.07, (0.15, 0.60, 0.15, 1.0), "green bell pepper"),
    "red_mug": _mug_kind("red_mug", (0.75, 0.12, 0.12, 1.0), WHITE, "red mug, 8 cm across, 9 cm tall"),
    "blue_mug": _mug_kind("blue_mug", (0.15, 0.30, 0.75, 1.0), WHITE, "blue mug, 8 cm across, 9 cm tall"),
    "green_mug": _mug_kind("green_mug", (0.20, 0.55, 0.30, 1.0), WHITE, "green mug, 8 cm across, 9 cm tall"),
    "saucepan": saucepan,
}
