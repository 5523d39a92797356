"""The table-top catalogue of the Goal and Long scenes: articulated fixtures and the objects they hold.

Cabinets with drawers (wooden, white), stoves with a knob (one and two burners), a wine rack and
bottle, a microwave with a hinged door, a desk caddy, a moka pot, mugs and a book.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from gdbench.catalogue.model import (
    RGBA,
    WHITE,
    WOOD,
    WOOD_DARK,
    Geom,
    Grasp,
    ObjectModel,
    Part,
    Region,
    open_box,
    ring,
    shift,
)
from gdbench.catalogue.tabletop import stove_top

# ---------------------------------------------------------------- articulated fixtures (Goal / Long suites)


def _drawer(name: str, z: float, inner: tuple[float, float], depth_front: float, travel: float,
            rgba: RGBA, handle_rgba: RGBA) -> Part:
    """A drawer sliding out along -x: tray, front panel and a bar handle, origin at the tray centre."""
    ix, iy = inner
    wall, height, floor = 0.008, 0.05, 0.008
    tray = open_box((ix, iy), wall, height, floor, -height / 2 - floor, rgba)
    front_x = -ix - wall - 0.006
    front = Geom("box", (0.006, iy + wall + 0.012, (height + floor) / 2 + 0.014), (front_x, 0, -floor / 2 + 0.008),
                 rgba)
    handle_x = front_x - 0.006 - 0.022
    handle = [
        Geom("box", (0.008, 0.05, 0.008), (handle_x, 0, 0.0), handle_rgba),
        Geom("box", (0.012, 0.006, 0.006), (handle_x + 0.016, 0.042, 0.0), handle_rgba),
        Geom("box", (0.012, 0.006, 0.006), (handle_x + 0.016, -0.042, 0.0), handle_rgba),
    ]
    return Part(
        name=name, joint="slide", pos=(0.0, 0.0, z), axis=(-1.0, 0.0, 0.0), limits=(0.0, travel),
        closed=0.0, opened=travel, geoms=(*tray, front, *handle), handle=(handle_x, 0.0, 0.0), handle_axis=1,
        regions={"inside": Region((0, 0, -height / 2 + 0.002 + height / 2), (ix, iy, height / 2 + 0.02))},
    )


def drawer_cabinet() -> ObjectModel:
    """A wooden cabinet with top, middle and bottom drawers on slide joints, opening towards -x."""
    hx, hy, hz = 0.11, 0.14, 0.16
    t = 0.01
    inner = (hx - 0.02, hy - 0.035)
    geoms = [
        Geom("box", (t / 2, hy, hz), (hx - t / 2, 0, 0), WOOD),  # back
        Geom("box", (hx, t / 2, hz), (0, hy - t / 2, 0), WOOD),  # sides
        Geom("box", (hx, t / 2, hz), (0, -hy + t / 2, 0), WOOD),
        Geom("box", (hx, hy, t / 2), (0, 0, hz - t / 2), WOOD),  # top
        Geom("box", (hx, hy, t / 2), (0, 0, -hz + t / 2), WOOD),  # bottom
    ]
    slot = (2 * hz - t) / 3
    zs = [-hz + t + slot * (k + 0.5) - 0.01 for k in range(3)][::-1]  # top, middle, bottom tray centres
    for k in range(1, 3):  # shelves between the drawers
        geoms.append(Geom("box", (hx - t, hy - t, 0.004), (0, 0, -hz + t / 2 + slot * k + 0.002), WOOD))
    parts = tuple(
        _drawer(name, z, inner, 0.0, 0.17, WOOD_DARK, (0.78, 0.78, 0.80, 1.0))
        for name, z in zip(("top_drawer", "middle_drawer", "bottom_drawer"), zs)
    )
    parts = tuple(Part(p.name, p.joint, (-0.012, 0.0, p.pos[2]), p.axis, p.limits, p.closed, p.opened, p.geoms,
                       p.handle, p.handle_axis, p.damping, p.frictionloss, p.regions) for p in parts)
    return ObjectModel(
        "drawer_cabinet",
        tuple(geoms),
        (hx, hy, hz),
        fixture=True,
        regions={"top": Region((0, 0, hz), (hx, hy, 0))},
        description="wooden cabinet with three drawers (top, middle, bottom) that open towards the robot",
        parts=parts,
    )


def knob_stove() -> ObjectModel:
    """A flat stove with a burner (``cook``/``top``), a ``front`` region and a knob on a hinge joint."""
    hx, hy, hz = 0.10, 0.10, 0.012
    geoms = stove_top(hx, hy, hz, burner_x=0.01)
    knob = Part(
        name="knob", joint="hinge", pos=(-hx + 0.025, hy - 0.025, hz), axis=(0.0, 0.0, 1.0),
        limits=(0.0, math.pi / 2), closed=0.0, opened=math.pi / 2,
        geoms=(Geom("cylinder", (0.016, 0.006), (0, 0, 0.006), (0.75, 0.75, 0.75, 1.0)),
               Geom("box", (0.022, 0.006, 0.012), (0, 0, 0.024), (0.85, 0.10, 0.10, 1.0))),
        handle=(0.0, 0.0, 0.028), handle_axis=0, damping=0.05, frictionloss=0.02,
    )
    return ObjectModel(
        "knob_stove",
        tuple(geoms),
        (hx, hy, hz + 0.036),
        fixture=True,
        regions={
            "top": Region((0.01, 0, hz), (0.06, 0.06, 0)),
            "cook": Region((0.01, 0, hz), (0.06, 0.06, 0)),
            # the table in front of the stove (towards the robot)
            "front": Region((-hx - 0.115, 0, -hz), (0.06, 0.08, 0), table=True),
        },
        description="flat stove with one burner and a knob (turn it a quarter turn to switch on)",
        parts=(knob,),
    )




def wine_bottle() -> ObjectModel:
    """A dark-green wine bottle standing upright, 19 cm tall, taken across its body."""
    r, body_h, neck_h = 0.03, 0.125, 0.065
    h = body_h + neck_h
    z0 = -h / 2
    green: RGBA = (0.10, 0.28, 0.14, 1.0)
    geoms = (
        Geom("cylinder", (r, body_h / 2), (0, 0, z0 + body_h / 2), green),
        Geom("cylinder", (r * 0.62, 0.012), (0, 0, z0 + body_h + 0.012), green),
        Geom("cylinder", (0.013, (neck_h - 0.024) / 2), (0, 0, z0 + body_h + 0.024 + (neck_h - 0.024) / 2), green),
        Geom("cylinder", (r + 0.001, 0.03), (0, 0, z0 + body_h * 0.5), (0.92, 0.88, 0.75, 1.0), collide=False),
        Geom("cylinder", (0.014, 0.008), (0, 0, h / 2 - 0.008), (0.45, 0.05, 0.08, 1.0), collide=False),
    )
    return ObjectModel("wine_bottle", geoms, (r, r, h / 2), density=700.0,
                       grasp=Grasp("body", z=body_h * 0.72, axis=1),
                       description="dark-green wine bottle with a cream label, 19 cm tall")


def wine_rack() -> ObjectModel:
    """A small bottle stand: a platform on four legs with a collar that holds a bottle upright."""
    hx = hy = 0.065
    height, plate_t, collar_h = 0.09, 0.01, 0.035
    hz = (height + collar_h) / 2
    z0 = -hz
    rgba: RGBA = (0.45, 0.28, 0.15, 1.0)
    geoms = [Geom("box", (hx, hy, 0.006), (0, 0, z0 + 0.006), rgba)]
    for sx in (-1, 1):
        for sy in (-1, 1):
            geoms.append(Geom("box", (0.008, 0.008, height / 2), (sx * (hx - 0.008), sy * (hy - 0.008), z0 + height / 2),
                              rgba))
    top_z = z0 + height
    geoms.append(Geom("box", (hx, hy, plate_t / 2), (0, 0, top_z - plate_t / 2), rgba))
    geoms += ring(0.056, 0.008, collar_h, top_z, (0.30, 0.18, 0.09, 1.0), n=12)
    return ObjectModel(
        "wine_rack",
        tuple(geoms),
        (hx, hy, hz),
        fixture=True,
        regions={"top": Region((0, 0, top_z), (0.035, 0.035, 0))},
        description="wooden wine rack: a platform 9 cm high whose collar holds one bottle upright",
    )




# ---------------------------------------------------------------- Long suite: pots, mugs, book, microwave, caddy


def moka_pot() -> ObjectModel:
    """An aluminium moka pot: lower boiler, waist, upper jug with a lid knob and a side handle (+x)."""
    alu: RGBA = (0.62, 0.63, 0.66, 1.0)
    dark: RGBA = (0.10, 0.10, 0.10, 1.0)
    r, h = 0.032, 0.13
    z0 = -h / 2
    geoms = [
        Geom("cylinder", (r, 0.028), (0, 0, z0 + 0.028), alu),  # boiler
        Geom("cylinder", (r * 0.8, 0.006), (0, 0, z0 + 0.062), dark),  # waist
        Geom("cylinder", (r * 0.95, 0.026), (0, 0, z0 + 0.094), alu),  # jug (grasped)
        Geom("cylinder", (r * 0.55, 0.005), (0, 0, z0 + 0.125), dark),  # lid knob
        Geom("box", (0.016, 0.006, 0.022), (r + 0.014, 0, z0 + 0.094), dark),  # handle
        Geom("box", (0.008, 0.005, 0.005), (-r - 0.004, 0, z0 + 0.114), alu),  # spout
    ]
    return ObjectModel(
        "moka_pot",
        tuple(geoms),
        (r + 0.03, r, h / 2),
        density=600.0,
        grasp=Grasp("body", z=0.095, axis=1),
        description="aluminium moka pot, 13 cm tall, black handle; grasped across its upper jug",
    )


def mug(kind: str, body: RGBA, band: RGBA, desc: str) -> ObjectModel:
    """A cup (floor + wall) with a handle on its +x side, pinched by the rim like a bowl."""
    r, h, t = 0.04, 0.09, 0.006
    geoms = [Geom("cylinder", (r - t / 2, t / 2), (0, 0, t / 2), body)]
    geoms += ring(r - t / 2, t, h - t, t, body, n=14)
    geoms.append(Geom("cylinder", (r + 0.0012, 0.012), (0, 0, h * 0.55), band, collide=False))
    geoms += [
        Geom("box", (0.006, 0.006, 0.024), (r + 0.018, 0, 0.045), body),  # handle grip
        Geom("box", (0.011, 0.006, 0.004), (r + 0.008, 0, 0.066), body),
        Geom("box", (0.011, 0.006, 0.004), (r + 0.008, 0, 0.024), body),
    ]
    return ObjectModel(
        kind,
        shift(geoms, -h / 2),
        (r + 0.024, r, h / 2),
        density=700.0,
        grasp=Grasp("rim", z=h - 0.012, radius=r - t / 2),
        regions={"top": Region((0, 0, -h / 2 + t), (r - t, r - t, 0))},
        description=desc,
    )


def white_mug() -> ObjectModel:
    return mug("white_mug", WHITE, (0.80, 0.80, 0.78, 1.0), "white mug, 8 cm across, 9 cm tall, handle on one side")


def yellow_white_mug() -> ObjectModel:
    return mug("yellow_white_mug", (0.96, 0.80, 0.15, 1.0), WHITE,
                "yellow mug with a white band, 8 cm across, 9 cm tall")


def book() -> ObjectModel:
    """A hardback standing upright: thin along x (3.2 cm), 12 cm wide, 16 cm tall."""
    hx, hy, hz = 0.016, 0.06, 0.08
    geoms = (
        Geom("box", (hx, hy, hz), (0, 0, 0), (0.15, 0.30, 0.60, 1.0)),
        Geom("box", (hx * 0.8, 0.003, hz * 0.95), (0, -hy - 0.002, 0), (0.92, 0.88, 0.75, 1.0), collide=False),
        Geom("box", (hx + 0.0008, hy * 0.6, hz * 0.15), (0, 0, hz * 0.4), (0.95, 0.75, 0.15, 1.0), collide=False),
    )
    return ObjectModel("book", geoms, (hx, hy, hz), density=500.0, friction=1.2,
                       grasp=Grasp("body", z=2 * hz * 0.75, axis=0),
                       description="blue hardback book standing upright, 16 x 12 x 3 cm; grasped across its thickness")


def microwave() -> ObjectModel:
    """A microwave whose cavity opens towards -x, closed by a door on a vertical hinge at its -y edge.

    The door (part ``door``) swings out towards the robot: 0 = closed, ``opened`` = 1.75 rad (100 deg).
    The cavity is tall (37 cm) so a hand holding a mug by its rim fits in, wrist and forearm
    included. Region ``inside``.
    """
    hx, hy, hz = 0.14, 0.17, 0.20
    t = 0.015
    body: RGBA = (0.22, 0.22, 0.24, 1.0)
    inner: RGBA = (0.80, 0.80, 0.76, 1.0)
    geoms = [
        Geom("box", (t / 2, hy, hz), (hx - t / 2, 0, 0), body),  # back
        Geom("box", (hx, hy, t / 2), (0, 0, hz - t / 2), body),  # roof
        Geom("box", (hx, hy, t / 2), (0, 0, -hz + t / 2), inner),  # floor
        Geom("box", (hx, t / 2, hz), (0, hy - t / 2, 0), body),  # left side
        Geom("box", (hx, t / 2, hz), (0, -hy + t / 2, 0), body),  # right side
    ]
    cavity_x = (-hx, hx - t)
    cavity_y = (-hy + t, hy - t)
    cz = (-hz + t, hz - t)
    door_w, door_t = 2 * hy, 0.02
    door = Part(
        name="door", joint="hinge", pos=(-hx - 0.002, -hy, 0.0), axis=(0.0, 0.0, 1.0),
        limits=(0.0, 1.8), closed=0.0, opened=1.75,
        geoms=(Geom("box", (door_t / 2, door_w / 2, hz), (-door_t / 2, door_w / 2, 0), body),
               Geom("box", (0.001, door_w * 0.32, hz * 0.7), (-door_t - 0.001, door_w * 0.42, 0),
                    (0.08, 0.10, 0.12, 1.0), collide=False),
               Geom("box", (0.008, 0.008, hz * 0.5), (-door_t - 0.012, door_w - 0.03, 0), (0.75, 0.75, 0.78, 1.0))),
        handle=(-door_t - 0.012, door_w - 0.03, 0.0), handle_axis=1, damping=0.3, frictionloss=0.05,
    )
    return ObjectModel(
        "microwave",
        tuple(geoms),
        (hx, hy, hz),
        fixture=True,
        regions={
            "inside": Region(((cavity_x[0] + cavity_x[1]) / 2, 0, (cz[0] + cz[1]) / 2),
                             ((cavity_x[1] - cavity_x[0]) / 2, (cavity_y[1] - cavity_y[0]) / 2, (cz[1] - cz[0]) / 2)),
            "top": Region((0, 0, hz), (hx, hy, 0)),
        },
        description="dark microwave, 28 x 34 x 40 cm, cavity open to the front, door hinged on its right edge",
        parts=(door,),
    )


def desk_caddy() -> ObjectModel:
    """A desk caddy with two slots side by side in depth: ``front_compartment`` (-x) and ``back_compartment`` (+x).

    Each slot is 6 cm deep (x) and 16 cm wide (y): an upright book fits only with its thin side along x.
    """
    slot_x, iy, wall, height, floor = 0.03, 0.08, 0.008, 0.07, 0.008
    hx = 2 * slot_x + 1.5 * wall
    hy = iy + wall
    hz = (floor + height) / 2
    rgba: RGBA = (0.30, 0.45, 0.35, 1.0)
    wz = -hz + floor + height / 2
    geoms = [
        Geom("box", (hx, hy, floor / 2), (0, 0, -hz + floor / 2), rgba),
        Geom("box", (wall / 2, hy, height / 2), (hx - wall / 2, 0, wz), rgba),
        Geom("box", (wall / 2, hy, height / 2), (-hx + wall / 2, 0, wz), rgba),
        Geom("box", (wall / 2, hy, height / 2), (0, 0, wz), rgba),  # divider
        Geom("box", (hx, wall / 2, height / 2), (0, hy - wall / 2, wz), rgba),
        Geom("box", (hx, wall / 2, height / 2), (0, -hy + wall / 2, wz), rgba),
    ]
    cx = wall / 2 + slot_x
    region_z = (-hz + floor + height / 2, height / 2 + 0.06)
    return ObjectModel(
        "desk_caddy",
        tuple(geoms),
        (hx, hy, hz),
        fixture=True,
        regions={
            "front_compartment": Region((-cx, 0, region_z[0]), (slot_x, iy, region_z[1])),
            "back_compartment": Region((cx, 0, region_z[0]), (slot_x, iy, region_z[1])),
        },
        description="green desk caddy with a front and a back compartment, each 6 x 16 cm, 7 cm deep",
    )


def two_burner_stove() -> ObjectModel:
    """A flat stove with two burners side by side (y) sharing one ``cook`` region, and a knob."""
    hx, hy, hz = 0.10, 0.17, 0.012
    dark: RGBA = (0.12, 0.12, 0.13, 1.0)
    geoms = [Geom("box", (hx, hy, hz), (0, 0, 0), dark)]
    for y in (-0.085, 0.085):
        geoms.append(Geom("cylinder", (0.055, 0.001), (0.01, y, hz), (0.55, 0.12, 0.08, 1.0), collide=False))
        geoms.append(Geom("cylinder", (0.035, 0.0015), (0.01, y, hz), (0.20, 0.20, 0.22, 1.0), collide=False))
    knob = Part(
        name="knob", joint="hinge", pos=(-hx + 0.025, 0.0, hz), axis=(0.0, 0.0, 1.0),
        limits=(0.0, math.pi / 2), closed=0.0, opened=math.pi / 2,
        geoms=(Geom("cylinder", (0.016, 0.006), (0, 0, 0.006), (0.75, 0.75, 0.75, 1.0)),
               Geom("box", (0.022, 0.006, 0.012), (0, 0, 0.024), (0.85, 0.10, 0.10, 1.0))),
        handle=(0.0, 0.0, 0.028), handle_axis=0, damping=0.05, frictionloss=0.02,
    )
    cook = Region((0.015, 0, hz), (0.055, 0.14, 0))
    return ObjectModel(
        "two_burner_stove",
        tuple(geoms),
        (hx, hy, hz + 0.036),
        fixture=True,
        regions={"top": cook, "cook": cook},
        description="flat stove with two burners side by side (one cook region for both) and a knob",
        parts=(knob,),
    )


def white_cabinet() -> ObjectModel:
    """The three-drawer cabinet in white, its drawers pulling out further (19 cm), so that a pulled-out
    bottom drawer is open from above clear of the drawers over it; the upper drawers have flat pulls
    and the bottom one a long pull, so a hand pushing that pull from above clears the pulls above."""
    m = drawer_cabinet()
    paint: RGBA = (0.90, 0.90, 0.86, 1.0)
    inner: RGBA = (0.78, 0.78, 0.74, 1.0)

    def recolour(gs: tuple[Geom, ...], rgba: RGBA) -> tuple[Geom, ...]:
        return tuple(Geom(g.type, g.size, g.pos, rgba if g.rgba in (WOOD, WOOD_DARK) else g.rgba, g.yaw, g.collide)
                     for g in gs)

    travel = 0.19
    steel: RGBA = (0.78, 0.78, 0.80, 1.0)
    parts = []
    for p in m.parts:
        front_face = p.geoms[5].pos[0] - p.geoms[5].size[0]  # the front panel's outer face
        if p.name == "bottom_drawer":  # a long pull standing 5.5 cm out: pushed shut from above
            hx = front_face - 0.055
            handle = (Geom("box", (0.008, 0.05, 0.008), (hx, 0, 0), steel),
                      Geom("box", (0.0235, 0.006, 0.006), (hx + 0.0315, 0.042, 0), steel),
                      Geom("box", (0.0235, 0.006, 0.006), (hx + 0.0315, -0.042, 0), steel))
        else:  # flat pulls, 1 cm out
            hx = front_face - 0.005
            handle = (Geom("box", (0.005, 0.05, 0.007), (hx, 0, 0.0), steel),)
        geoms = (*recolour(p.geoms[:6], inner), *handle)
        parts.append(Part(p.name, p.joint, p.pos, p.axis, (0.0, travel), p.closed, travel, geoms,
                          (hx, 0.0, 0.0), p.handle_axis, p.damping, p.frictionloss, p.regions))
    return ObjectModel("white_cabinet", recolour(m.geoms, paint), m.half_size, True, m.density, m.friction, None,
                       m.regions, "white cabinet with three drawers (top, middle, bottom) that pull out 19 cm "
                       "towards the robot; flat pulls on the upper two, a long pull on the bottom one", tuple(parts))


# the Goal and Long scenes' fixtures and objects, by the stable names suite files use
ARTICULATED: dict[str, Callable[[], ObjectModel]] = {
    "drawer_cabinet": drawer_cabinet,
    "knob_stove": knob_stove,
    "wine_bottle": wine_bottle,
    "wine_rack": wine_rack,
    "white_cabinet": white_cabinet,
    "moka_pot": moka_pot,
    "white_mug": white_mug,
    "yellow_white_mug": yellow_white_mug,
    "book": book,
    "microwave": microwave,
    "desk_caddy": desk_caddy,
    "two_burner_stove": two_burner_stove,
}
