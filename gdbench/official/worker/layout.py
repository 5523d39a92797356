"""``object_shift`` on an official LIBERO scene: the task's movable objects moved on their support.

Part of the worker in the benchmark's interpreter (:mod:`gdbench.official.worker`): standard library,
numpy and MuJoCo only. gdbench's own envs shift objects with ``gdbench.sim.perturb``, which reads
gdbench's catalogue; an official scene has no catalogue, so this module measures what it needs from
the benchmark's model, and the levels mean the same: ``shift_m`` moves each movable object that
distance in a direction drawn per object, ``swap`` trades the table positions of two movable
objects (pairs with a goal object first, in an order drawn per trial). Each object keeps its height
and yaw.

What may move, read from the restored init state by a ray cast straight down from each object's
centre (its own geoms skipped):

* an object whose ray first meets the task's workspace (the ``main_table``, ``living_room_table``
  or ``floor`` the BDDL's regions are on) is *movable*;
* an object whose ray meets another object rides on it and moves with it;
* an object standing on or in a fixture (a cabinet's drawer, a stove, a rack) stays.

A candidate is accepted only when, after ``mj_forward``, no contact appears between bodies that did
not touch in the init state, no goal predicate of the BDDL becomes true, and each moved object's
centre is still over the same support at the same height (within 1 cm) and inside the area the
task's own placement spans (the movable objects' extent, grown by :data:`AREA_MARGIN`): a spot off
the table or out of the scene's reach is refused, and the direction is drawn again. An object for
which no spot is found in :data:`ATTEMPTS` draws stays where it was, and the detail says so.

Every draw comes from ``numpy.random.default_rng(seed)``, the seed gdbench derives from (suite,
task, trial, axis, level): the same trial gets the same moved scene in any process.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .scene_facts import body_points, workspaces

AREA_MARGIN = 0.03  # metres beyond the movable objects' extent a shifted object's centre may go
HEIGHT_TOLERANCE = 0.01  # metres: the support under a moved object must be this level with its own
ATTEMPTS = 50
FREE_JOINT = 0


def _r(values: Any) -> list[float]:
    return [round(float(v), 4) for v in np.asarray(values, dtype=np.float64).reshape(-1)]


class Layout:
    """The movable objects of one restored official scene, their riders and supports, and the checks."""

    def __init__(self, inner: Any) -> None:
        import mujoco

        self.inner = inner
        self.model, self.data = inner.sim.model._model, inner.sim.data._data
        m, d = self.model, self.data
        mujoco.mj_forward(m, d)
        self.root = np.asarray(m.body_rootid)
        self._points: dict[str, np.ndarray] = {}
        self.objects: dict[str, int] = {}  # object -> its root body
        self.adr: dict[str, int] = {}  # object -> its free joint's qpos address
        for name in inner.objects_dict:
            body = int(inner.obj_body_id[name])
            j = int(m.body_jntadr[body])
            if j >= 0 and int(m.jnt_type[j]) == FREE_JOINT:
                self.objects[name] = int(self.root[body])
                self.adr[name] = int(m.jnt_qposadr[j])
        by_root = {b: n for n, b in self.objects.items()}
        self.workspace_bodies = self._workspace_bodies()
        self.support: dict[str, tuple[str, float]] = {}  # object -> (what is under it, that surface's height)
        for name in self.objects:
            hit = self.support_of(name)
            if hit is not None:
                body, z = hit
                self.support[name] = ("workspace" if body in self.workspace_bodies else by_root.get(body, f"body {body}"), z)
        self.movable = [n for n in self.objects if self.support.get(n, ("",))[0] == "workspace"]
        self.riders = {n: [r for r in self.objects if self._rests_on(r, n)] for n in self.movable}
        self.goal_objects = {str(a) for term in inner.parsed_problem["goal_state"] for a in term[1:]}
        xy = np.array([d.xpos[self.objects[n]][:2] for n in self.movable]).reshape(-1, 2)
        self.area = ((xy.min(axis=0) - AREA_MARGIN, xy.max(axis=0) + AREA_MARGIN) if len(xy)
                     else (np.zeros(2), np.zeros(2)))
        self.base_contacts = self.contacts()
        self.base_truth = self.truth()

    # -- what the scene is made of
    def _workspace_bodies(self) -> set[int]:
        """The root bodies of the workspace's geoms (the world body for the floor)."""
        m = self.model
        names = workspaces(self.inner)
        out = {0} if "floor" in names else set()
        for s in range(m.nsite):
            site = m.site(s).name
            if any(site.startswith(n + "_") for n in names):
                out.add(int(self.root[int(m.site_bodyid[s])]))
        for b in range(m.nbody):
            if any(m.body(b).name.startswith(n) for n in names):
                out.add(int(self.root[b]))
        return out

    def _rests_on(self, rider: str, base: str) -> bool:
        """``rider`` stands on ``base`` (directly or through what stands on it)."""
        seen = set()
        while rider not in seen:
            seen.add(rider)
            under = self.support.get(rider, ("",))[0]
            if under == base:
                return True
            if under not in self.objects:
                return False
            rider = under
        return False

    def extent(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """An object's world bounding box, from its collision geoms' points (measured once)."""
        d = self.data
        body = self.objects[name]
        local = self._points.get(name)
        if local is None:
            local = self._points[name] = body_points(self.inner.sim, body)
        world = np.asarray(d.xpos[body]) + local @ np.asarray(d.xmat[body]).reshape(3, 3).T
        return world.min(axis=0), world.max(axis=0)

    def center(self, name: str) -> np.ndarray:
        """The middle of an object's bounding box."""
        lo, hi = self.extent(name)
        return (lo + hi) / 2

    def support_of(self, name: str) -> tuple[int, float] | None:
        """What is under an object's middle, and the height where: a ray down from its centre (through
        its own geoms, which it skips; an official object's collision boxes may reach below the
        surface it stands on, so its lowest point is no place to start); from just below its top
        where the centre is under that surface (a flat object sunk into the floor plane)."""
        lo, hi = self.extent(name)
        middle = (lo + hi) / 2
        return self._below(name, middle) or self._below(name, np.array([middle[0], middle[1], hi[2] - 1e-3]))

    def _below(self, name: str, start: np.ndarray) -> tuple[int, float] | None:
        """The first body (root) a ray straight down from ``start`` meets outside ``name``'s own
        geoms, and the height where it meets it."""
        import mujoco

        m, d = self.model, self.data
        own = self.objects[name]
        point = np.array(start, dtype=np.float64)
        down = np.array([0.0, 0.0, -1.0])
        geom = np.zeros(1, dtype=np.int32)
        for _ in range(32):
            dist = mujoco.mj_ray(m, d, point, down, None, 1, own, geom)
            if dist < 0:
                return None
            hit = int(self.root[int(m.geom_bodyid[int(geom[0])])])
            point = point + down * dist
            if hit != own:
                return hit, float(point[2])
            point = point + down * 1e-4  # a geom of its own below its root body: look on below it
        return None

    # -- the checks
    def contacts(self) -> set[tuple[int, int]]:
        m, d = self.model, self.data
        out = set()
        for c in d.contact[: d.ncon]:
            a, b = int(self.root[int(m.geom_bodyid[c.geom1])]), int(self.root[int(m.geom_bodyid[c.geom2])])
            if a != b:
                out.add((min(a, b), max(a, b)))
        return out

    def truth(self) -> list[bool]:
        return [bool(self.inner._eval_predicate(term)) for term in self.inner.parsed_problem["goal_state"]]

    def accept(self, qpos: np.ndarray, moved: list[str]) -> bool:
        """``qpos`` is acceptable (see the module docstring); the data is left at it."""
        import mujoco

        m, d = self.model, self.data
        d.qpos[:] = qpos
        mujoco.mj_forward(m, d)
        if not self.contacts() <= self.base_contacts:
            return False
        if any(now and not before for now, before in zip(self.truth(), self.base_truth)):
            return False
        lo, hi = self.area
        for name in moved:
            c = self.center(name)
            if not (np.all(c[:2] >= lo) and np.all(c[:2] <= hi)):
                return False
            hit = self.support_of(name)
            under, z = self.support[name]
            if hit is None or abs(hit[1] - z) > HEIGHT_TOLERANCE:
                return False
            if (hit[0] in self.workspace_bodies) != (under == "workspace"):
                return False
        return True

    def moved(self, qpos: np.ndarray, name: str, dx: float, dy: float) -> np.ndarray:
        out = qpos.copy()
        for n in (name, *self.riders.get(name, ())):
            out[self.adr[n]] += dx
            out[self.adr[n] + 1] += dy
        return out

    # -- the axis's levels
    def shift(self, qpos: np.ndarray, step: float, rng: np.random.Generator) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for name in self.movable:
            for attempt in range(1, ATTEMPTS + 1):
                theta = float(rng.uniform(0.0, 2 * math.pi))
                dx, dy = step * math.cos(theta), step * math.sin(theta)
                trial = self.moved(qpos, name, dx, dy)
                if self.accept(trial, [name, *self.riders[name]]):
                    qpos[:] = trial
                    out[name] = {"offset_m": _r([dx, dy]), "direction_deg": round(math.degrees(theta), 2),
                                 "attempts": attempt}
                    break
            else:
                out[name] = {"offset_m": [0.0, 0.0], "kept": "no free spot in any direction drawn"}
        return out

    def swap(self, qpos: np.ndarray, rng: np.random.Generator) -> dict[str, Any]:
        objs = self.movable
        pairs = [(a, b) for i, a in enumerate(objs) for b in objs[i + 1:]]
        order = [pairs[i] for i in rng.permutation(len(pairs))]
        order.sort(key=lambda p: not ({p[0], p[1]} & self.goal_objects))
        for a, b in order:
            (xa, ya), (xb, yb) = qpos[self.adr[a]: self.adr[a] + 2], qpos[self.adr[b]: self.adr[b] + 2]
            trial = self.moved(self.moved(qpos, a, xb - xa, yb - ya), b, xa - xb, ya - yb)
            if self.accept(trial, [a, b, *self.riders[a], *self.riders[b]]):
                qpos[:] = trial
                return {"swapped": [a, b], "offsets_m": {a: _r([xb - xa, yb - ya]), b: _r([xa - xb, ya - yb])}}
        return {"swapped": [], "kept": "no pair of movable objects can swap places"}


def shift_objects(inner: Any, perturbations: list[dict[str, Any]]) -> dict[str, Any]:
    """Apply the ``object_shift`` perturbations (``{"key", "params", "seed"}`` each) to the restored
    scene's ``qpos`` (left in the simulator, not yet restored whole) and return each one's detail."""
    layout = Layout(inner)
    qpos = np.asarray(layout.data.qpos, dtype=np.float64).copy()
    out: dict[str, Any] = {}
    for p in perturbations:
        rng = np.random.default_rng(int(p["seed"]))
        params = p["params"]
        detail = (layout.swap(qpos, rng) if params.get("swap")
                  else {"objects": layout.shift(qpos, float(params["shift_m"]), rng)})
        detail["movable"] = list(layout.movable)
        riders = {r for rs in layout.riders.values() for r in rs}
        detail["stay"] = {n: layout.support.get(n, ("nothing below",))[0] for n in layout.objects
                          if n not in layout.movable and n not in riders}
        out[str(p["key"])] = detail
    layout.data.qpos[:] = qpos
    return out
