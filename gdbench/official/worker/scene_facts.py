"""What a privileged policy may know of an official LIBERO scene, read from the benchmark's own model.

Part of the worker in the benchmark's interpreter (:mod:`gdbench.official.worker`): it imports only
the standard library, numpy and MuJoCo, never gdbench.

* :class:`SceneFacts`: each object's and fixture's geometry in the form gdbench's scripted expert
  reads (``TaskInfo.objects``: half sizes, bottom and top, reach, how to grasp it, its regions),
  measured from the official meshes (the vertices of its collision geoms, in its body frame), not
  from gdbench's catalogue;
* :func:`goal_terms`: the BDDL goal as ``(predicate, subject, target, region)`` tuples;
* :meth:`SceneFacts.poses`: the poses the expert servoes on (objects, fixtures, the table), position and a
  w x y z quaternion, as gdbench's own envs give them.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

GRIPPER_SPAN = 0.075  # metres between the Panda's open fingertips, less a margin
GEOM_BOX, GEOM_CYLINDER, GEOM_MESH = 6, 5, 7
PREDICATES = {"on": "On", "in": "In", "open": "Open", "close": "Close", "turnon": "TurnOn", "turnoff": "TurnOff"}


def _raw(sim: Any) -> tuple[Any, Any]:
    return sim.model._model, sim.data._data


def _subtree(model: Any, root: int) -> list[int]:
    """The bodies of ``root``'s subtree (itself first)."""
    out = [root]
    for b in range(root + 1, model.nbody):
        p = int(model.body_parentid[b])
        while p not in (0, root):
            p = int(model.body_parentid[p])
        if p == root:
            out.append(b)
    return out


def _quat_mat(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _in_root(model: Any, body: int, root: int) -> tuple[np.ndarray, np.ndarray]:
    """A body's frame in its ancestor ``root``'s frame, from the model alone (no state: the same
    numbers whichever trial the env restored first)."""
    pos, rot = np.zeros(3), np.eye(3)
    while body != root:
        r = _quat_mat(np.asarray(model.body_quat[body], dtype=np.float64))
        pos = np.asarray(model.body_pos[body], dtype=np.float64) + r @ pos
        rot = r @ rot
        body = int(model.body_parentid[body])
    return pos, rot


def _geom_points(model: Any, g: int, root: int) -> np.ndarray:
    """Points bounding one geom (its mesh vertices, or its primitive's corners) in ``root``'s frame."""
    kind, size = int(model.geom_type[g]), model.geom_size[g]
    if kind == GEOM_MESH:
        m = int(model.geom_dataid[g])
        adr, n = int(model.mesh_vertadr[m]), int(model.mesh_vertnum[m])
        local = np.asarray(model.mesh_vert[adr:adr + n], dtype=np.float64)
    elif kind == GEOM_CYLINDER:
        a = np.linspace(0, 2 * math.pi, 16, endpoint=False)
        ring = np.stack([size[0] * np.cos(a), size[0] * np.sin(a)], axis=1)
        local = np.concatenate([np.c_[ring, np.full(16, z)] for z in (-size[1], size[1])])
    else:  # box, sphere, capsule, ellipsoid: their bounding box
        half = np.array([size[0], size[1] if kind == GEOM_BOX else size[0], size[2] if kind == GEOM_BOX else size[0]])
        local = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    bpos, brot = _in_root(model, int(model.geom_bodyid[g]), root)
    gpos = bpos + brot @ np.asarray(model.geom_pos[g], dtype=np.float64)
    grot = brot @ _quat_mat(np.asarray(model.geom_quat[g], dtype=np.float64))
    return gpos + local @ grot.T


def _subtree_geoms(model: Any, body: int) -> list[int]:
    """The geoms of a body and of every body below it."""
    bodies = set(_subtree(model, body))
    return [g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in bodies]


def body_points(sim: Any, body: int) -> np.ndarray:
    """Points of the collision geoms of a body's subtree (every geom if none collides), in its frame."""
    model, _ = _raw(sim)
    geoms = _subtree_geoms(model, body)
    colliding = [g for g in geoms if model.geom_contype[g] or model.geom_conaffinity[g]]
    return np.concatenate([_geom_points(model, g, body) for g in (colliding or geoms)])


def _hollow(sim: Any, center: np.ndarray, top: float, bottom: float, body: int) -> bool:
    """A downward ray through the middle of the object hits its own floor well below its top (a bowl).

    Only the object's own geoms are cast against: the facts are measured in whatever scene the
    worker holds (before any trial is restored, the constructor's placement, where another object
    or a fixture may stand over this one), and must not depend on it."""
    import mujoco

    model, data = _raw(sim)
    start = np.array([center[0], center[1], top + 0.05])
    down = np.array([0.0, 0.0, -1.0])
    hits = []
    for g in _subtree_geoms(model, body):
        if int(model.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_MESH):
            dist = mujoco.mj_rayMesh(model, data, g, start, down)
        else:
            dist = mujoco.mju_rayGeom(data.geom_xpos[g], data.geom_xmat[g], model.geom_size[g], start, down,
                                      int(model.geom_type[g]))
        if dist >= 0:
            hits.append(dist)
    if not hits:
        return False
    hit = start[2] - min(hits)
    return hit < top - 0.35 * (top - bottom)


def _body_frame(sim: Any, body: int) -> tuple[np.ndarray, np.ndarray]:
    _, data = _raw(sim)
    return np.asarray(data.xpos[body], dtype=np.float64), np.asarray(data.xmat[body], dtype=np.float64).reshape(3, 3)


def upright(rot: np.ndarray) -> np.ndarray:
    """The body-frame rotation ``q`` that turns a body's frame so its third axis is the body axis
    pointing most nearly up (many official meshes are modelled y-up): ``rot @ q`` is the frame the
    facts and poses are given in."""
    up = int(np.argmax(np.abs(rot[2])))
    z = np.zeros(3)
    z[up] = np.sign(rot[2, up]) or 1.0
    x = np.zeros(3)
    x[(up + 1) % 3] = 1.0
    return np.column_stack([x, np.cross(z, x), z])


def geometry(sim: Any, body: int, fixture: bool, q: np.ndarray) -> dict[str, Any]:
    """One object's (or fixture's) facts, measured in its upright frame (``q``) from the model."""
    local = body_points(sim, body) @ q
    lo, hi = local.min(axis=0), local.max(axis=0)
    bottom, top = float(lo[2]), float(hi[2])
    half = (hi - lo) / 2
    mid = (hi + lo) / 2
    radius = float(np.max(np.linalg.norm(local[:, :2], axis=1)))
    pos, rot = _body_frame(sim, body)
    frame = rot @ q
    facts: dict[str, Any] = {"kind": "fixture" if fixture else "object", "fixture": fixture,
                             "half_size": [float(h) for h in half], "center": [float(m) for m in mid],
                             "bottom": bottom, "top": top, "radius": radius, "grasp": None,
                             "regions": {"top": {"center": [float(mid[0]), float(mid[1]), top],
                                                 "half": [0.012, 0.012, 0.0], "table": False}},
                             "parts": {}}
    if fixture:
        return facts
    height = top - bottom
    narrow, wide = (0, 1) if half[0] <= half[1] else (1, 0)
    if 2 * half[narrow] <= GRIPPER_SPAN:
        round_ = half[wide] < 1.2 * half[narrow]
        # pinch a tall thing above its middle, a low one just below its top
        z = min(0.6 * height, height - 0.015) if height > 0.06 else max(0.5 * height, height - 0.015)
        facts["grasp"] = {"kind": "body", "z": float(z), "axis": int(narrow), "radius": 0.0, "round": bool(round_)}
    elif height > 0.03 and _hollow(sim, pos + frame @ mid, pos[2] + top, pos[2] + bottom, body):
        rim = float(min(half[narrow], half[wide])) - 0.008
        facts["grasp"] = {"kind": "rim", "z": float(height - 0.012), "axis": int(narrow), "radius": rim, "round": True}
    # (wider than the hand and not hollow, a plate: pushed, not grasped)
    return facts


def _site_region(sim: Any, site: int, owner: int, q: np.ndarray, on: bool) -> dict[str, Any]:
    """A BDDL region (a box site) in its owner's upright frame: for ``On`` the top face of the box,
    for ``In`` the box itself."""
    model, _ = _raw(sim)
    bpos, brot = _in_root(model, int(model.site_bodyid[site]), owner)
    center = q.T @ (bpos + brot @ np.asarray(model.site_pos[site], dtype=np.float64))
    smat = q.T @ brot @ _quat_mat(np.asarray(model.site_quat[site], dtype=np.float64))
    half = np.abs(smat) @ np.asarray(model.site_size[site], dtype=np.float64)
    if on:
        return {"center": [float(center[0]), float(center[1]), float(center[2] + half[2])],
                "half": [float(half[0]), float(half[1]), 0.0], "table": False}
    return {"center": [float(c) for c in center], "half": [float(h) for h in half], "table": False}


def _owner(inner: Any, site_name: str) -> tuple[str, str]:
    """The object or fixture a BDDL region belongs to, and the region's name on it."""
    for name in sorted({*inner.objects_dict, *inner.fixtures_dict, *workspaces(inner)}, key=len, reverse=True):
        if site_name.startswith(name + "_"):
            return name, site_name[len(name) + 1:]
    raise KeyError(f"region {site_name!r} belongs to no object, fixture or the table")


def workspaces(inner: Any) -> set[str]:
    """The arena's surfaces the BDDL's regions are on (``main_table``, ``living_room_table``, ``floor``)."""
    return {str(r["target"]) for r in inner.parsed_problem["regions"].values()
            if r.get("target") and r["target"] not in inner.objects_dict and r["target"] not in inner.fixtures_dict}


def _body_of(inner: Any, name: str) -> int:
    if name in workspaces(inner):  # the body the workspace's region sites hang from
        model = inner.sim.model._model
        return next(int(model.site_bodyid[s]) for s in range(model.nsite) if model.site(s).name.startswith(name + "_"))
    return int(inner.obj_body_id[name])


def goal_terms(inner: Any) -> list[tuple[str, str, str, str]]:
    """The task's BDDL goal as gdbench's (predicate, subject, target, region) tuples."""
    out = []
    for term in inner.parsed_problem["goal_state"]:
        pred = PREDICATES.get(str(term[0]).lower())
        if pred is None:
            raise KeyError(f"BDDL predicate {term[0]!r} has no gdbench counterpart; known: {', '.join(PREDICATES)}")
        args = [str(a) for a in term[1:]]
        if pred in ("On", "In"):
            subject, where = args
            if where in inner.objects_dict or where in inner.fixtures_dict:
                out.append((pred, subject, where, "top"))
            else:
                owner, region = _owner(inner, where)
                out.append((pred, subject, owner, region))
        else:
            where = args[0]
            if where in inner.objects_dict or where in inner.fixtures_dict:
                out.append((pred, where, "", ""))
            else:
                owner, region = _owner(inner, where)
                out.append((pred, owner, "", region))
    return out


JOINT_SLIDE, JOINT_HINGE = 2, 3


def _ranges(fixture: Any, kind: str, limits: tuple[float, float]) -> tuple[float, float]:
    """The closed and the open joint position of a fixture's part: the ends of the joint's travel on
    the side of the benchmark's closed (off) and of its open (on) ranges, so that gdbench's openness
    thresholds fall inside the benchmark's ranges."""
    art = fixture.object_properties["articulation"]
    if kind == "hinge_on":
        off, on = art["default_turnoff_ranges"], art["default_turnon_ranges"]
    else:
        off, on = art["default_close_ranges"], art["default_open_ranges"]
    lo, hi = limits
    return (hi, lo) if min(on) < min(off) else (lo, hi)


def _part(sim: Any, fixture: Any, root: int, q: np.ndarray, joint: int) -> dict[str, Any]:
    """One moving part (a drawer on its slide, a knob on its hinge) in the fixture's upright frame:
    the joint, the direction it opens, its handle (in the part's frame), its closed and open joint
    positions. A drawer's handle is the middle of its front, where it stands out furthest along the
    opening direction; a knob's is the top of its bar."""
    model, _ = _raw(sim)
    body = int(model.jnt_bodyid[joint])
    kind = int(model.jnt_type[joint])
    bpos, brot = _in_root(model, body, root)
    pts = body_points(sim, body) @ q  # the part's points in its own (upright-turned) frame
    axis_part = q.T @ np.asarray(model.jnt_axis[joint], dtype=np.float64)  # the joint axis, part frame
    turning = hasattr(fixture, "turn_on")
    lo_q, hi_q = (float(v) for v in model.jnt_range[joint])
    closed, opened = _ranges(fixture, "hinge_on" if turning else "slide", (lo_q, hi_q))
    sign = 1.0 if opened > closed else -1.0
    if kind == JOINT_SLIDE:
        u = sign * axis_part  # the way it opens, in the part frame
        proj = pts @ u
        front = pts[proj >= proj.max() - 0.01]
        handle = front.mean(axis=0)
        handle_axis = next(a for a in range(3) if a != int(np.argmax(np.abs(u))) and a != 2)
    else:
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        handle = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[2] - 0.006])
        handle_axis = 0 if hi[0] - lo[0] >= hi[1] - lo[1] else 1
    axis = sign * (q.T @ brot @ np.asarray(model.jnt_axis[joint], dtype=np.float64))  # fixture frame
    return {"joint": "slide" if kind == JOINT_SLIDE else "hinge", "axis": [float(v) for v in axis],
            "handle": [float(v) for v in handle], "handle_axis": int(handle_axis), "closed": closed, "opened": opened,
            "pos": [float(v) for v in q.T @ bpos], "limits": [lo_q, hi_q], "on_range": None, "sets": None,
            "regions": {}, "body": body}


class SceneFacts:
    """The facts of one task's scene: measured once (the geometry does not change between trials),
    and the poses of each step in the same upright frames."""

    def __init__(self, inner: Any) -> None:
        self.goal = goal_terms(inner)
        names = [*inner.objects_dict, *inner.fixtures_dict]
        tables = workspaces(inner)
        names += sorted({t for _, _, t, _ in self.goal if t in tables})
        sim = inner.sim
        self.grip_site = int(sim.model.site_name2id("gripper0_grip_site"))  # the eef the OSC controller turns
        self.bodies = {n: _body_of(inner, n) for n in names}
        self.frames = {n: upright(_body_frame(sim, b)[1]) for n, b in self.bodies.items()}
        self.objects = {n: geometry(sim, b, n not in inner.objects_dict, self.frames[n]) for n, b in self.bodies.items()}
        model, _ = _raw(sim)
        self.parts: dict[str, tuple[int, np.ndarray, int]] = {}  # "fixture.part" -> (body, frame turn, qpos adr)
        for name in inner.fixtures_dict:
            root, q = self.bodies[name], self.frames[name]
            bodies = set(_subtree(model, root))
            for j in range(model.njnt):
                if int(model.jnt_bodyid[j]) not in bodies or int(model.jnt_type[j]) not in (JOINT_SLIDE, JOINT_HINGE):
                    continue
                jname = model.joint(j).name
                part = next((site[len(name) + 1:] for site, obj in inner.object_sites_dict.items()
                             if getattr(obj, "parent_name", None) == name and jname in (obj.joints or [])),
                            jname[len(name) + 1:])
                spec = _part(sim, inner.fixtures_dict[name], root, q, j)
                self.parts[f"{name}.{part}"] = (spec.pop("body"), q, int(model.jnt_qposadr[j]))
                self.objects[name]["parts"][part] = spec
        self.goal = [self._resolve_part(g) for g in self.goal]
        for pred, _, target, region in self.goal:
            if pred not in ("On", "In") or region == "top":
                continue
            site = int(sim.model.site_name2id(f"{target}_{region}"))
            if region in self.objects[target]["parts"]:  # a region of a moving part (a drawer's inside)
                body, q, _ = self.parts[f"{target}.{region}"]
                reg = _site_region(sim, site, body, q, pred == "On")
                self.objects[target]["parts"][region]["regions"]["inside" if pred == "In" else "top"] = reg
            else:
                self.objects[target]["regions"][region] = _site_region(sim, site, self.bodies[target],
                                                                       self.frames[target], pred == "On")
        for table in tables & set(self.objects):
            self.objects[table]["regions"] = {k: {**v, "table": True} for k, v in self.objects[table]["regions"].items()}

    def _resolve_part(self, goal: tuple[str, str, str, str]) -> tuple[str, str, str, str]:
        """A joint goal on a whole fixture (``(turnon flat_stove_1)``) names its one moving part."""
        pred, subject, target, region = goal
        if pred in ("On", "In") or region:
            return goal
        parts = list(self.objects[subject]["parts"]) if subject in self.objects else []
        if len(parts) != 1:
            raise KeyError(f"goal {goal}: {subject} has {len(parts)} moving parts ({', '.join(parts)}); "
                           "which one the goal means is not known")
        return (pred, subject, target, parts[0])

    def poses(self, sim: Any) -> dict[str, np.ndarray]:
        """Position and w x y z quaternion of each object's and fixture's upright frame."""
        import mujoco

        _, data = _raw(sim)
        out = {}
        quat = np.zeros(4)
        for name, b in self.bodies.items():
            mujoco.mju_mat2Quat(quat, (np.asarray(data.xmat[b]).reshape(3, 3) @ self.frames[name]).reshape(-1))
            out[name] = np.concatenate([data.xpos[b], quat]).astype(np.float64)
        for key, (b, q, adr) in self.parts.items():
            mujoco.mju_mat2Quat(quat, (np.asarray(data.xmat[b]).reshape(3, 3) @ q).reshape(-1))
            out[key] = np.concatenate([data.xpos[b], quat, [data.qpos[adr]]]).astype(np.float64)
        return out
