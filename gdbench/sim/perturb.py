"""The scene perturbation axes (camera, lighting, texture, distractors, robot_init, object_shift) inside the envs.

One function per axis; each takes the simulated scene (MuJoCo model/data and what the env knows of
the task) and a generator from :func:`gdbench.suites.perturbations.perturbation_rng`, changes the
scene, and returns what it did as a JSON-safe dict (the env's ``perturbation_detail()``). The
visual axes write model arrays (camera poses, lights, colours); :class:`ModelOriginals` restores
them before every trial so offsets never accumulate. The physical axes write ``qpos`` of the
restored frozen state (object positions, the arm's joints); the env then restores that state as a
whole, so MuJoCo's integration state and the controllers' goals start from the perturbed pose.

Distractors need bodies in the model: an env built with a ``distractors`` perturbation adds them
(:func:`distractor_kinds`) after the task's objects, parked out of sight, and maps each frozen
state onto the larger model with :class:`StateEmbedding`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from gdbench.catalogue import ObjectModel
from gdbench.geometry import segment_distance
from gdbench.sim.placement import Footprint, footprint

JSON = dict[str, Any]
TABLE_GEOMS = ("table_visual",)
# low, graspable-size objects (never a task's own kind): what a distractor can be
DISTRACTOR_POOL = ("chocolate_pudding", "tomato_sauce", "butter", "cream_cheese", "alphabet_soup", "lemon", "apple",
                   "ramekin", "ketchup")
PARK_X, PARK_Y0, PARK_STEP = 1.5, 0.6, 0.3  # parked distractors: a row on the floor, behind every policy camera
GOAL_CLEARANCE = 0.06  # metres of free table between a distractor and a goal object (beyond the footprints)
PATH_CLEARANCE = 0.05  # ... and between a distractor and the straight path from a goal's subject to its target
ATTEMPTS = 200


def _r(x: Any, nd: int = 4) -> Any:
    """JSON-safe rounded numbers (floats, arrays)."""
    a = np.asarray(x, dtype=np.float64)
    return round(float(a), nd) if a.ndim == 0 else [round(float(v), nd) for v in a.reshape(-1)]


def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of ``angle`` radians about the unit ``axis``."""
    q = np.empty(4)
    mujoco.mju_axisAngle2Quat(q, np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis), angle)
    m = np.empty(9)
    mujoco.mju_quat2Mat(m, q)
    return m.reshape(3, 3)


def _mat_quat(mat: np.ndarray) -> np.ndarray:
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(mat, dtype=np.float64).reshape(9))
    return q


# ---------------------------------------------------------------------------- model originals
class ModelOriginals:
    """The model arrays the visual axes write, as built; :meth:`restore` puts them back."""

    FIELDS = ("cam_pos", "cam_quat", "light_diffuse", "light_specular", "light_ambient", "light_dir", "geom_rgba",
              "geom_matid")

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.arrays = {f: getattr(model, f).copy() for f in self.FIELDS}
        h = model.vis.headlight
        self.headlight = (h.ambient.copy(), h.diffuse.copy(), h.specular.copy())

    def restore(self) -> None:
        for f, a in self.arrays.items():
            getattr(self.model, f)[:] = a
        h = self.model.vis.headlight
        h.ambient[:], h.diffuse[:], h.specular[:] = self.headlight


# ---------------------------------------------------------------------------- camera
def look_at_point(pos: np.ndarray, rot: np.ndarray, plane_z: float) -> np.ndarray:
    """Where a camera's view axis (its -z) meets the plane ``z = plane_z`` (1 m ahead if it never does)."""
    ahead = -rot[:, 2]
    if ahead[2] < -1e-6:
        return pos + ahead * ((plane_z - pos[2]) / ahead[2])
    return pos + ahead


def move_cameras(model: mujoco.MjModel, data: mujoco.MjData, cameras: Sequence[str], params: Any,
                 rng: np.random.Generator, plane_z: float) -> JSON:
    """Turn each fixed camera about the point it looks at (yaw about the world's z, pitch about the
    camera's horizontal axis) and move it along its view axis; the signs are drawn per camera.
    ``data`` must hold the restored trial's kinematics; :func:`mujoco.mj_camlight` updates its poses."""
    out: JSON = {}
    for name in cameras:
        i = model.camera(name).id
        if model.cam_mode[i] != mujoco.mjtCamLight.mjCAMLIGHT_FIXED:
            continue
        yaw = float(params["yaw_deg"]) * float(rng.choice((-1.0, 1.0)))
        pitch = float(params["pitch_deg"]) * float(rng.choice((-1.0, 1.0)))
        dist = float(params["distance_m"]) * float(rng.choice((-1.0, 1.0)))
        p, rot = data.cam_xpos[i].copy(), data.cam_xmat[i].reshape(3, 3).copy()
        target = look_at_point(p, rot, plane_z)
        turn = _rot(np.array([0.0, 0.0, 1.0]), math.radians(yaw)) @ _rot(rot[:, 0], math.radians(pitch))
        v = turn @ (p - target)
        v *= max(np.linalg.norm(v) + dist, 0.05) / np.linalg.norm(v)
        new_p, new_rot = target + v, turn @ rot
        b = model.cam_bodyid[i]
        bpos, brot = data.xpos[b], data.xmat[b].reshape(3, 3)
        model.cam_pos[i] = brot.T @ (new_p - bpos)
        model.cam_quat[i] = _mat_quat(brot.T @ new_rot)
        out[name] = {"yaw_deg": yaw, "pitch_deg": pitch, "distance_m": dist, "look_at": _r(target),
                     "position": _r(new_p)}
    mujoco.mj_camlight(model, data)
    return out


# ---------------------------------------------------------------------------- lighting
def relight(model: mujoco.MjModel, params: Any, rng: np.random.Generator) -> JSON:
    """Scale every light (and the headlight) by ``intensity``, tint it by ``tint``, and turn each
    light's direction by ``turn_deg`` about a horizontal axis whose azimuth is drawn per trial."""
    scale = float(params.get("intensity", 1.0)) * np.asarray(params.get("tint", (1.0, 1.0, 1.0)), dtype=np.float64)
    for f in ("light_diffuse", "light_specular", "light_ambient"):
        getattr(model, f)[:] = getattr(model, f) * scale
    h = model.vis.headlight
    h.ambient[:], h.diffuse[:], h.specular[:] = h.ambient * scale, h.diffuse * scale, h.specular * scale
    out: JSON = {"scale": _r(scale)}
    turn = float(params.get("turn_deg", 0.0))
    if turn:
        azimuth = float(rng.uniform(0.0, 2 * math.pi))
        r = _rot(np.array([math.cos(azimuth), math.sin(azimuth), 0.0]), math.radians(turn))
        for i in range(model.nlight):
            model.light_dir[i] = r @ model.light_dir[i]
        out.update(turn_deg=turn, axis_azimuth_deg=round(math.degrees(azimuth), 2),
                   directions=[_r(d) for d in model.light_dir])
    return out


# ---------------------------------------------------------------------------- texture
def background_geoms(model: mujoco.MjModel) -> dict[str, list[int]]:
    """The floor and wall geoms (walls: ``wall_*`` and a kitchen's backsplash), by group."""
    out: dict[str, list[int]] = {"floor": [], "walls": []}
    for i in range(model.ngeom):
        name = model.geom(i).name
        if name == "floor":
            out["floor"].append(i)
        elif name.startswith("wall_") or name == "kitchen_backsplash":
            out["walls"].append(i)
    return out


def recolour(model: mujoco.MjModel, params: Any, rng: np.random.Generator) -> JSON:
    """Plain colours drawn per trial for the table top (``table``) and/or the floor and the walls
    (``background``); their materials (and so textures) are dropped for the trial."""
    groups: dict[str, list[int]] = {}
    if params.get("table"):
        groups["table"] = [model.geom(n).id for n in TABLE_GEOMS]
    if params.get("background"):
        groups.update(background_geoms(model))
    out: JSON = {}
    for name, ids in groups.items():
        colour = rng.uniform(0.05, 0.95, 3)
        for i in ids:
            model.geom_rgba[i, :3] = colour
            model.geom_matid[i] = -1
        out[name] = _r(colour, 3)
    return out


# ---------------------------------------------------------------------------- robot_init
def robot_geoms(model: mujoco.MjModel, joint_qpos_adr: Iterable[int]) -> np.ndarray:
    """Whether each geom belongs to the robot whose arm joints sit at ``joint_qpos_adr``."""
    adr = {int(a) for a in joint_qpos_adr}
    roots = {int(model.body_rootid[model.jnt_bodyid[j]]) for j in range(model.njnt) if int(model.jnt_qposadr[j]) in adr}
    return np.isin(model.body_rootid[model.geom_bodyid], list(roots))


def robot_contacts(data: mujoco.MjData, is_robot: np.ndarray) -> set[tuple[int, int]]:
    """Geom pairs in contact with one side on the robot and the other not."""
    n = data.ncon
    g = data.contact.geom[:n]
    mixed = is_robot[g[:, 0]] != is_robot[g[:, 1]]
    return {(int(a), int(b)) for a, b in g[mixed]}


def offset_joints(model: mujoco.MjModel, data: mujoco.MjData, qpos_adr: Sequence[int], params: Any,
                  rng: np.random.Generator, names: Sequence[str]) -> JSON:
    """Offset the arm joints at ``qpos_adr`` by N(0, ``joint_std_rad``) each (inside the joints' ranges),
    drawn again (same generator) while the new pose touches something the frozen pose did not."""
    adr = np.asarray(qpos_adr, dtype=np.int64)
    is_robot = robot_geoms(model, adr)
    mujoco.mj_forward(model, data)
    before = robot_contacts(data, is_robot)
    q0 = data.qpos[adr].copy()
    jids = [int(np.flatnonzero(model.jnt_qposadr == a)[0]) for a in adr]
    lo = np.array([model.jnt_range[j, 0] if model.jnt_limited[j] else -np.inf for j in jids])
    hi = np.array([model.jnt_range[j, 1] if model.jnt_limited[j] else np.inf for j in jids])
    std = float(params["joint_std_rad"])
    for attempt in range(1, 51):
        q = np.clip(q0 + rng.normal(0.0, std, len(adr)), lo, hi)
        data.qpos[adr] = q
        mujoco.mj_forward(model, data)
        if robot_contacts(data, is_robot) <= before:
            break
    else:
        data.qpos[adr] = q = q0
        attempt = 0
    return {"joints": list(names), "offsets_rad": _r(q - q0), "attempts": attempt}


# ---------------------------------------------------------------------------- the table's objects
@dataclass
class Placed:
    """A movable object on a support (the table, or a fixture's region), where it stands now."""

    name: str  # scene name
    model: ObjectModel
    qpos_adr: int
    riders: list[str]  # scene names of the objects resting on it (moved with it)

    def xy_yaw(self, qpos: np.ndarray) -> tuple[float, float, float]:
        a = self.qpos_adr
        w, x, y, z = qpos[a + 3 : a + 7]
        return float(qpos[a]), float(qpos[a + 1]), math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))

    def footprint(self, qpos: np.ndarray, dx: float = 0.0, dy: float = 0.0) -> Footprint:
        x, y, yaw = self.xy_yaw(qpos)
        return footprint(self.model, x + dx, y + dy, yaw)


def grown(fp: Footprint, by: float) -> Footprint:
    return Footprint(fp.cx, fp.cy, fp.hx + by, fp.hy + by, fp.yaw)


def inside(fp: Footprint, bounds: tuple[float, float, float, float]) -> bool:
    """Whether the whole footprint lies in the box ``(xmin, xmax, ymin, ymax)``."""
    c, s = abs(math.cos(fp.yaw)), abs(math.sin(fp.yaw))
    ex, ey = c * fp.hx + s * fp.hy, s * fp.hx + c * fp.hy
    xmin, xmax, ymin, ymax = bounds
    return xmin <= fp.cx - ex and fp.cx + ex <= xmax and ymin <= fp.cy - ey and fp.cy + ey <= ymax


def move_xy(qpos: np.ndarray, adr: Sequence[int], dx: float, dy: float) -> None:
    for a in adr:
        qpos[a] += dx
        qpos[a + 1] += dy


@dataclass
class Table:
    """What the physical axes know of a scene: its movable objects on supports, the obstacles that
    never move (fixtures, objects inside fixtures), where objects may stand, and which objects the
    goal names. ``check(qpos)`` restores a candidate and says whether it is acceptable (no goal
    predicate newly true, no new contact between the objects)."""

    movable: list[Placed]
    obstacles: list[Footprint]
    bounds: tuple[float, float, float, float]  # the area objects may stand in (x min, max, y min, max)
    goal_objects: set[str]
    check: Callable[[np.ndarray], bool]
    region_of: dict[str, Callable[[Footprint], bool]] | None = None  # per object: allowed spots (kitchens)
    # one movable object's swap: the (x, y) mirrored across its area's centre line (None: no mirror)
    mirror: Callable[[str, float, float], tuple[float, float] | None] | None = None

    def allowed(self, name: str, fp: Footprint) -> bool:
        if self.region_of and name in self.region_of:
            return self.region_of[name](fp)
        return inside(fp, self.bounds)


def _free(fp: Footprint, others: Iterable[Footprint]) -> bool:
    return not any(fp.overlaps(o) for o in others)


def shift_objects(table: Table, qpos: np.ndarray, params: Any, rng: np.random.Generator,
                  qpos_adr: dict[str, int]) -> JSON:
    """Shift each movable object (with what rests on it) by ``shift_m`` in a direction drawn per
    object, clear of the other objects and fixtures, inside the allowed area; a direction is
    drawn again until the spot is free (an object for which none is found stays)."""
    step = float(params["shift_m"])
    out: JSON = {}
    for k, obj in enumerate(table.movable):
        others = table.obstacles + [o.footprint(qpos) for j, o in enumerate(table.movable) if j != k]
        for attempt in range(1, 51):
            theta = float(rng.uniform(0.0, 2 * math.pi))
            dx, dy = step * math.cos(theta), step * math.sin(theta)
            fp = obj.footprint(qpos, dx, dy)
            if not (table.allowed(obj.name, fp) and _free(fp, others)):
                continue
            trial = qpos.copy()
            move_xy(trial, [qpos_adr[n] for n in (obj.name, *obj.riders)], dx, dy)
            if table.check(trial):
                qpos[:] = trial
                out[obj.name] = {"offset_m": _r([dx, dy]), "direction_deg": round(math.degrees(theta), 2),
                                 "attempts": attempt}
                break
        else:
            out[obj.name] = {"offset_m": [0.0, 0.0], "kept": "no free spot in any direction drawn"}
    return out


def swap_objects(table: Table, qpos: np.ndarray, rng: np.random.Generator, qpos_adr: dict[str, int]) -> JSON:
    """Swap the table positions (x, y; each keeps its height and yaw) of two movable objects: the pairs
    with a goal object first (in an order drawn per trial), the first whose swap leaves every object
    clear of the others; with one movable object, mirror it across its allowed area's centre line."""
    objs = table.movable
    pairs = [(a, b) for a in range(len(objs)) for b in range(a + 1, len(objs))]
    order = [pairs[i] for i in rng.permutation(len(pairs))]
    order.sort(key=lambda p: not ({objs[p[0]].name, objs[p[1]].name} & table.goal_objects))
    for a, b in order:
        oa, ob = objs[a], objs[b]
        (xa, ya, _), (xb, yb, _) = oa.xy_yaw(qpos), ob.xy_yaw(qpos)
        moves = {a: (xb - xa, yb - ya), b: (xa - xb, ya - yb)}
        fps = {k: objs[k].footprint(qpos, *moves[k]) for k in (a, b)}
        rest = table.obstacles + [o.footprint(qpos) for j, o in enumerate(objs) if j not in (a, b)]
        if not all(table.allowed(objs[k].name, fps[k]) and _free(fps[k], rest) for k in (a, b)):
            continue
        if fps[a].overlaps(fps[b]):
            continue
        trial = qpos.copy()
        for k, (dx, dy) in moves.items():
            move_xy(trial, [qpos_adr[n] for n in (objs[k].name, *objs[k].riders)], dx, dy)
        if table.check(trial):
            qpos[:] = trial
            return {"swapped": [oa.name, ob.name], "offsets_m": {oa.name: _r(moves[a]), ob.name: _r(moves[b])}}
    if len(objs) == 1:
        obj = objs[0]
        x, y, _ = obj.xy_yaw(qpos)
        mirror = table.mirror(obj.name, x, y) if table.mirror else None
        if mirror is not None:
            dx, dy = mirror[0] - x, mirror[1] - y
            fp = obj.footprint(qpos, dx, dy)
            trial = qpos.copy()
            move_xy(trial, [qpos_adr[n] for n in (obj.name, *obj.riders)], dx, dy)
            if table.allowed(obj.name, fp) and _free(fp, table.obstacles) and table.check(trial):
                qpos[:] = trial
                return {"mirrored": obj.name, "offset_m": _r([dx, dy]),
                        "note": "one movable object: mirrored across its area's centre line"}
    return {"swapped": [], "kept": "no pair of movable objects can swap places"}


# ---------------------------------------------------------------------------- distractors
def distractor_kinds(count: int, task_kinds: Iterable[str]) -> list[str]:
    """The ``count`` catalogue kinds an env's distractors are (never a kind the task uses)."""
    used = set(task_kinds)
    kinds = [k for k in DISTRACTOR_POOL if k not in used]
    if count > len(kinds):
        raise ValueError(f"{count} distractors asked for, the pool has {len(kinds)} kinds the task does not use")
    return kinds[:count]


def park_pose(k: int, model: ObjectModel) -> tuple[np.ndarray, np.ndarray]:
    """Where distractor ``k`` waits when a trial does not use it: on the floor behind the cameras."""
    return np.array([PARK_X, PARK_Y0 + PARK_STEP * k, -model.bottom + 0.002]), np.array([1.0, 0.0, 0.0, 0.0])


def sweep_zone(fixture: Footprint) -> Footprint:
    """The patch in front of a fixture (its -x face, towards the robot) that its door sweeps or its drawer
    slides over, as deep as the fixture is wide: kept clear of distractors when a goal works that fixture."""
    reach = 2 * fixture.hy
    lx = -(fixture.hx + reach / 2)
    return Footprint(fixture.cx + math.cos(fixture.yaw) * lx, fixture.cy + math.sin(fixture.yaw) * lx, reach / 2,
                     fixture.hy, fixture.yaw)


def place_distractors(table: Table, qpos: np.ndarray, distractors: Sequence[Placed], area: tuple[float, float, float, float],
                      paths: Sequence[tuple[np.ndarray, np.ndarray]], top_z: float, rng: np.random.Generator) -> JSON:
    """Put each distractor at a spot drawn in ``area`` (table x/y box) that is clear of every object
    and fixture, ``GOAL_CLEARANCE`` from the goal's objects and ``PATH_CLEARANCE`` from each straight
    ``paths`` segment (subject -> target); a random yaw. Unplaceable ones stay parked."""
    taken = list(table.obstacles)
    goal_fps = []
    for o in table.movable:
        fp = o.footprint(qpos)
        (goal_fps if o.name in table.goal_objects else taken).append(fp)
    out: JSON = {}
    for d in distractors:
        xmin, xmax, ymin, ymax = d.model.xy_bounds
        radius = math.hypot(max(abs(xmin), abs(xmax)), max(abs(ymin), abs(ymax)))
        for attempt in range(1, ATTEMPTS + 1):
            x, y = float(rng.uniform(area[0], area[1])), float(rng.uniform(area[2], area[3]))
            yaw = float(rng.uniform(-math.pi, math.pi))
            fp = footprint(d.model, x, y, yaw)
            if not inside(fp, area) or not _free(fp, taken):
                continue
            if not _free(grown(fp, GOAL_CLEARANCE / 2), [grown(g, GOAL_CLEARANCE / 2) for g in goal_fps]):
                continue
            if any(segment_distance(np.array([x, y]), a, b) < radius + PATH_CLEARANCE for a, b in paths):
                continue
            trial = qpos.copy()
            a = d.qpos_adr
            trial[a : a + 3] = (x, y, top_z - d.model.bottom + 0.002)
            trial[a + 3 : a + 7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
            if table.check(trial):
                qpos[:] = trial
                taken.append(fp)
                out[d.name] = {"kind": d.model.kind, "position": _r([x, y]), "yaw": round(yaw, 4),
                               "attempts": attempt}
                break
        else:
            out[d.name] = {"kind": d.model.kind, "position": None, "kept": "parked: no free spot found"}
    return out


# ---------------------------------------------------------------------------- frozen states, larger model
class StateEmbedding:
    """Maps a frozen state of the model without distractors onto the model with them (their bodies and
    free joints are the model's last; each starts parked at rest)."""

    def __init__(self, model: mujoco.MjModel, qpos_adr: Sequence[int], body_ids: Sequence[int],
                 parked_qpos: np.ndarray) -> None:
        k = len(qpos_adr)
        if sorted(int(a) for a in qpos_adr) != list(range(model.nq - 7 * k, model.nq, 7)):
            raise RuntimeError("distractor joints are not the model's last joints; cannot embed frozen states")
        if sorted(int(b) for b in body_ids) != list(range(model.nbody - k, model.nbody)):
            raise RuntimeError("distractor bodies are not the model's last bodies; cannot embed frozen states")
        extra = {mujoco.mjtState.mjSTATE_QPOS: np.asarray(parked_qpos, dtype=np.float64),
                 mujoco.mjtState.mjSTATE_QVEL: np.zeros(6 * k), mujoco.mjtState.mjSTATE_WARMSTART: np.zeros(6 * k),
                 mujoco.mjtState.mjSTATE_QFRC_APPLIED: np.zeros(6 * k),
                 mujoco.mjtState.mjSTATE_XFRC_APPLIED: np.zeros(6 * k)}
        spec = int(mujoco.mjtState.mjSTATE_INTEGRATION)
        self.parts: list[tuple[int, np.ndarray]] = []  # (frozen-state size of the component, what follows it)
        for bit in range(mujoco.mjtState.mjNSTATE.value):
            flag = 1 << bit
            if spec & flag:
                comp = mujoco.mjtState(flag)
                add = extra.get(comp, np.zeros(0))
                self.parts.append((int(mujoco.mj_stateSize(model, flag)) - len(add), add))
        self.base_size = sum(n for n, _ in self.parts)
        self.size = int(mujoco.mj_stateSize(model, spec))

    def __call__(self, state: np.ndarray) -> np.ndarray:
        if state.shape == (self.size,):
            return state
        if state.shape != (self.base_size,):
            raise ValueError(f"state has shape {state.shape}; frozen states have {self.base_size} values")
        out, i = [], 0
        for n, add in self.parts:
            out += [state[i : i + n], add]
            i += n
        return np.concatenate(out)


# ---------------------------------------------------------------------------- applying a run's axes
PHYSICAL_ORDER = ("object_shift", "distractors", "robot_init")  # objects first, then distractors around them
VISUAL_ORDER = ("camera", "lighting", "texture")


@dataclass(frozen=True)
class Layout:
    """What an env tells :func:`apply_physical` about its restored trial: the table's objects, where
    distractors may go, the goal's paths (subject -> target, table x/y), the support's height."""

    table: Table
    distractors: list[Placed]
    distractor_area: tuple[float, float, float, float]
    paths: list[tuple[np.ndarray, np.ndarray]]
    top_z: float
    arm_qpos_adr: list[int]
    arm_joints: list[str]
    qpos_adr: dict[str, int]  # every free object's qpos address, by scene name


def apply_physical(perturbations: Sequence[Any], rng_of: Callable[[Any], np.random.Generator], layout: Layout,
                   model: mujoco.MjModel, data: mujoco.MjData, joint_std_scale: float = 1.0) -> JSON:
    """Apply the physical axes among ``perturbations`` to ``data.qpos`` (the restored trial) in
    :data:`PHYSICAL_ORDER` (``robot_init``'s spread times ``joint_std_scale``, the family's); returns
    each one's detail keyed by ``axis=level``."""
    by_axis = {p.axis: p for p in perturbations}
    adr = layout.qpos_adr
    out: JSON = {}
    qpos = data.qpos.copy()
    for axis in PHYSICAL_ORDER:
        p = by_axis.get(axis)
        if p is None:
            continue
        rng = rng_of(p)
        if axis == "object_shift":
            if p.params.get("swap"):
                out[p.key] = swap_objects(layout.table, qpos, rng, adr)
            else:
                out[p.key] = {"objects": shift_objects(layout.table, qpos, p.params, rng, adr)}
        elif axis == "distractors":
            out[p.key] = {"objects": place_distractors(layout.table, qpos, layout.distractors[: int(p.params["count"])],
                                                       layout.distractor_area, layout.paths, layout.top_z, rng)}
        else:
            data.qpos[:] = qpos
            std = float(p.params["joint_std_rad"]) * joint_std_scale
            out[p.key] = offset_joints(model, data, layout.arm_qpos_adr, {"joint_std_rad": std}, rng, layout.arm_joints)
            out[p.key]["joint_std_rad"] = std
            qpos = data.qpos.copy()
    data.qpos[:] = qpos
    return out
