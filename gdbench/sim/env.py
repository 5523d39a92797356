"""``GdbenchEnv``: one Gymnasium environment per task, built once, reset to frozen trials.

Observation (``spaces.Dict``):

* ``state`` (8,) float64, the LIBERO 8-D state exactly as openpi's LIBERO client sends it: the grip
  site's world position (3, robosuite's ``robot0_eef_pos``), the axis-angle of the hand body's
  world quaternion (3, ``quat2axisangle(robot0_eef_quat)``: robosuite reads ``eef_quat`` from the
  hand body, not the grip site, and the formula keeps the quaternion's sign, so a half turn with
  the hand pointing down does not flip), gripper finger joint positions (2);
* ``instruction``: the task's language instruction (``spaces.Text``);
* ``privileged`` (only with ``privileged=True``; off by default): ``{name: (7,) pos + wxyz quat}`` for every object and fixture,
  ``{"fixture.part": (8,) pos + quat + joint position}`` for every moving part, plus ``eef``
  (the grip site's pos + wxyz quat; ``state`` reads the hand body's orientation) — what scripted
  experts read; learned policies should not;
* ``<camera>_image`` (H, W, 3) uint8 and optionally ``<camera>_depth`` (H, W, 1) float32 metres,
  for each configured camera, in robosuite's raw orientation (see :mod:`gdbench.sim.cameras`).

Actions: ``Box(-1, 1, (7,))`` OSC_POSE deltas (position, axis-angle rotation) and the gripper
(-1 open, +1 close), at 20 Hz. ``info["success"]`` is true when every goal predicate holds;
``info["subgoals"]`` maps each predicate to its truth. ``terminated`` on success, ``truncated``
after ``settle_steps + max_steps`` steps.

For speed the protocol runner uses :meth:`GdbenchEnv.advance` (physics + goal check, no
observation) and :meth:`GdbenchEnv.observe` (only the cameras a policy will read).
"""

from __future__ import annotations

import copy
import string
from typing import TYPE_CHECKING, Any, ClassVar

import mujoco
import numpy as np
from gymnasium import spaces

from gdbench.catalogue import build_model
from gdbench.geometry import quat_xyzw_to_axis_angle, wxyz_to_xyzw
from gdbench.sim import perturb as pt
from gdbench.sim.cameras import CameraRenderer
from gdbench.sim.contract import TaskEnv
from gdbench.sim.placement import footprint, sample_poses
from gdbench.sim.predicates import BoundAway, BoundJointState, BoundRelation, Snapshot
from gdbench.sim.scene import SceneObject, TableScene, state_hash
from gdbench.suites.goals import AWAY_OBJECT, AWAY_PART
from gdbench.suites.perturbations import Perturbation, check_family, perturbation_rng, perturbation_set

if TYPE_CHECKING:
    from gdbench.suites.spec import TabletopTask

CAMERAS = ("agentview", "robot0_eye_in_hand")
# where the LIBERO-style table's objects may stand after a shift, and where distractors go (x min, max, y min, max)
REACHABLE = (-0.3, 0.25, -0.38, 0.38)
DISTRACTOR_AREA = (-0.28, 0.22, -0.35, 0.35)
INSTRUCTION_CHARSET = string.ascii_letters + string.digits + " ,.;:'-_()&/"


def mat_to_quat(mat: np.ndarray) -> np.ndarray:
    """The (w, x, y, z) quaternion of a rotation matrix by MuJoCo's ``mju_mat2Quat``."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(mat, dtype=np.float64).reshape(9))
    return q


def reset_options(options: dict[str, Any] | None, init_states: np.ndarray | None, env_id: str
                  ) -> tuple[int | None, np.ndarray | None]:
    """``reset`` options of every gdbench env: ``{"trial": i}`` (frozen init state i) or
    ``{"state": s}``; returns (trial or None, the state to start from or None for a fresh one)."""
    options = dict(options or {})
    trial = options.pop("trial", None)
    state = options.pop("state", None)
    if options:
        raise ValueError(f"unknown reset option(s) {sorted(options)}; valid options: trial, state")
    if trial is None:
        return None, state
    if init_states is None:
        raise ValueError(f"{env_id} has no frozen init states; reset without a trial")
    if isinstance(trial, bool) or not isinstance(trial, (int, np.integer)) or not 0 <= trial < len(init_states):
        raise ValueError(f"trial must be an integer in [0, {len(init_states) - 1}], got {trial!r}")
    return int(trial), init_states[int(trial)]


def checked_action(action: np.ndarray, size: int, layout: str) -> np.ndarray:
    """The action as a finite float64 vector of ``size`` values (``layout`` names them in errors)."""
    a = np.asarray(action, dtype=np.float64).reshape(-1)
    if a.shape != (size,):
        raise ValueError(f"action must have {size} values ({layout}), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"action contains NaN or inf: {a.tolist()}")
    return a


class GdbenchEnv(TaskEnv):
    """A LIBERO-style table-top task on robosuite; see the module docstring for the spaces."""

    available_cameras: ClassVar[tuple[str, ...]] = CAMERAS
    action_dim: ClassVar[int] = 7
    action_layout: ClassVar[str] = "dx dy dz, rx ry rz, gripper"
    state_dim: ClassVar[int] = 8
    render_camera: ClassVar[str] = "agentview"  # what render() shows (upright)
    view_cameras: ClassVar[tuple[str, ...]] = CAMERAS  # what videos and recordings show
    noop_action: ClassVar[np.ndarray] = np.array([0, 0, 0, 0, 0, 0, -1.0])  # settle: arm still, gripper open
    perturbed_cameras: ClassVar[tuple[str, ...]] = ("agentview",)  # the camera axis moves these (never the wrist's)
    joint_std_scale: ClassVar[float] = 1.0  # robot_init: the level's joint_std_rad times this

    def __init__(
        self,
        task: TabletopTask,
        init_states: np.ndarray | None = None,
        cameras: tuple[str, ...] | list[str] = CAMERAS,
        image_size: int | tuple[int, int] = 256,
        depth: bool = False,
        privileged: bool = False,
        render_mode: str | None = None,
        perturbations: tuple[Perturbation, ...] | list[Perturbation | str] = (),
    ) -> None:
        unknown = [c for c in cameras if c not in self.available_cameras]
        if unknown:
            raise ValueError(f"unknown camera(s) {unknown}; valid cameras: {', '.join(self.available_cameras)}")
        self._set_render_mode(render_mode)
        self.task = task
        self.cameras = tuple(cameras)
        h, w = (image_size, image_size) if isinstance(image_size, int) else image_size
        self.image_hw = (int(h), int(w))
        self.depth = bool(depth)
        self.privileged = bool(privileged)
        self._set_perturbations(task, perturbations)
        self.scene = self._make_scene(task)
        self.object_names = [o.name for o in task.objects]
        self.goal = [self._bind(p) for p in task.goal]
        self.max_episode_steps = task.settle_steps + task.max_steps
        self._renderers: dict[tuple[int, int], CameraRenderer] = {}
        if init_states is not None:
            init_states = np.asarray(init_states, dtype=np.float64)
            if init_states.ndim != 2 or init_states.shape[1] != self._frozen_state_size():
                raise ValueError(
                    f"init states of {task.suite}/{task.name} have shape {init_states.shape}; this scene's "
                    f"state has {self.scene.state_size()} values (regenerate with `gdbench plan --write`)"
                )
        self.init_states = init_states
        self.action_space = spaces.Box(-1.0, 1.0, (self.action_dim,), dtype=np.float32)
        obs: dict[str, spaces.Space] = {
            "state": spaces.Box(-np.inf, np.inf, (self.state_dim,), dtype=np.float64),
            "instruction": spaces.Text(max_length=512, min_length=1, charset=INSTRUCTION_CHARSET),
        }
        if self.privileged:
            pose = spaces.Box(-np.inf, np.inf, (7,), dtype=np.float64)
            part = spaces.Box(-np.inf, np.inf, (8,), dtype=np.float64)  # pose + joint position
            obs["privileged"] = spaces.Dict(
                {**{n: pose for n in self.object_names}, **{k: part for k in self.scene.part_keys}, "eef": pose}
            )
        for cam in self.cameras:
            obs[f"{cam}_image"] = spaces.Box(0, 255, (*self.image_hw, 3), dtype=np.uint8)
            if self.depth:
                obs[f"{cam}_depth"] = spaces.Box(0.0, np.inf, (*self.image_hw, 1), dtype=np.float32)
        self.observation_space = spaces.Dict(obs)
        self._steps = 0
        self._trial: int | None = None
        self._init_hash = ""

    # ------------------------------------------------------------------ set-up
    def _make_scene(self, task: TabletopTask) -> TableScene:
        """The robosuite scene of ``task`` (built once; trials restore states into it), with the run's
        distractors (if any) as the last objects."""
        return TableScene(tuple(SceneObject(o.name, o.model(), o.fixed_pose) for o in task.objects)
                          + self._distractor_objects())

    # ------------------------------------------------------------------ perturbations (gdbench.sim.perturb)
    def _set_perturbations(self, task: TabletopTask, perturbations: Any) -> None:
        """Keep the run's scene perturbations (refusing axes the family does not define); the
        observation and language kinds are the runner's."""
        perts = perturbation_set(perturbations)
        check_family(perts, task.family, task.suite)
        self.perturbations = tuple(p for p in perts if p.kind == "scene")
        self._perturb_key = (task.suite, task.name)
        self._detail: dict[str, dict[str, Any]] = {}
        self._originals: dict[int, pt.ModelOriginals] = {}
        self._embeddings: dict[int, pt.StateEmbedding] = {}
        count = max((int(p.params["count"]) for p in self.perturbations if p.axis == "distractors"), default=0)
        self._distractor_kinds = pt.distractor_kinds(count, self._task_kinds()) if count else []

    def _task_kinds(self) -> set[str]:
        return {o.kind for o in self.task.objects}

    def _distractor_objects(self) -> tuple[SceneObject, ...]:
        return tuple(SceneObject(f"distractor_{k}", build_model(kind), None) for k, kind in enumerate(self._distractor_kinds))

    def _distractor_parks(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        return {f"distractor_{k}": pt.park_pose(k, build_model(kind)) for k, kind in enumerate(self._distractor_kinds)}

    def _embedding(self) -> pt.StateEmbedding | None:
        """The current scene's map of frozen states onto its model with distractors (None without)."""
        if not self._distractor_kinds:
            return None
        scene = self.scene
        e = self._embeddings.get(id(scene))
        if e is None:
            names = [f"distractor_{k}" for k in range(len(self._distractor_kinds))]
            parks = self._distractor_parks()
            parked = np.concatenate([np.concatenate(parks[n]) for n in names])
            bodies = [int(scene.body_ids[scene.object_index[n]]) for n in names]
            e = self._embeddings[id(scene)] = pt.StateEmbedding(
                scene.mj_model, [scene.free_qpos_adr[n] for n in names], bodies, parked)
        return e

    def _frozen_state_size(self) -> int:
        e = self._embedding()
        return self.scene.state_size() if e is None else e.base_size

    def draw_perturbations_as(self, task_key: str) -> None:
        """Draw the scene perturbations of the trials restored from now on under ``task_key`` in place
        of the task's name (``gdbench demos --perturb`` uses ``demo:<task>:<attempt>``, so a demo's
        draws are its own, never an evaluation trial's)."""
        self._perturb_key = (self.task.suite, str(task_key))

    def perturbation_detail(self) -> dict[str, dict[str, Any]]:
        """What the scene perturbations did on the current trial, keyed by ``axis=level`` (JSON-safe):
        camera offsets, light scales, colours, distractor spots, object offsets, joint offsets; the
        physical axes also give ``perturbed_state_hash`` (the episode's ``init_state_hash`` stays the
        frozen state's, so clean and perturbed episodes of a trial pair). Empty on a clean env and
        when a reset names no trial."""
        return copy.deepcopy(self._detail)

    def _apply_perturbations(self) -> None:
        """Put the current scene's model arrays back as built, then apply the run's scene
        perturbations to the restored trial (physical ones by restoring the perturbed state whole,
        so the controllers' goals start from it)."""
        scene = self.scene
        m, d = scene.mj_model, scene.mj_data
        originals = self._originals.get(id(scene))
        if originals is None:
            if not self.perturbations:
                return
            originals = self._originals[id(scene)] = pt.ModelOriginals(m)
        originals.restore()
        mujoco.mj_camlight(m, d)  # the cameras' world poses as built (a previous trial may have moved them)
        self._detail = {}
        if self._trial is None or not self.perturbations:
            return
        suite, task = self._perturb_key
        trial = self._trial

        def rng_of(p: Perturbation) -> np.random.Generator:
            return perturbation_rng(suite, task, trial, p.axis, p.level)

        physical = [p for p in self.perturbations if p.axis in pt.PHYSICAL_ORDER]
        if physical:
            frozen = scene.get_state()
            detail = pt.apply_physical(physical, rng_of, self._layout(), m, d, self.joint_std_scale)
            perturbed = scene.get_state()
            scene.restore(perturbed)  # whole: mj_resetData + mj_setState, the controllers' goals from the new pose
            h = state_hash(scene.get_state())  # what state_hash() reports at the trial's start
            for p in physical:
                detail[p.key]["perturbed_state_hash"] = h
                detail[p.key]["changed"] = bool(not np.array_equal(perturbed, frozen))
            self._detail.update(detail)
        for p in self.perturbations:
            if p.axis == "camera":
                self._detail[p.key] = pt.move_cameras(m, d, self.perturbed_cameras, p.params, rng_of(p),
                                                      scene.arena.top_z)
            elif p.axis == "lighting":
                self._detail[p.key] = pt.relight(m, p.params, rng_of(p))
            elif p.axis == "texture":
                self._detail[p.key] = pt.recolour(m, p.params, rng_of(p))

    def _checker(self) -> Any:
        """``check(qpos)``: a candidate pose is acceptable when no goal predicate becomes true and no
        new contact appears among the objects, fixtures, table and robot (the data is left at it)."""
        scene = self.scene
        m, d = scene.mj_model, scene.mj_data
        mujoco.mj_forward(m, d)
        base_truth = self._evaluate()
        base_contacts = scene.contact_pairs()

        def check(qpos: np.ndarray) -> bool:
            d.qpos[:] = qpos
            mujoco.mj_forward(m, d)
            truth = self._evaluate()
            if any(v and not base_truth[k] for k, v in truth.items()):
                return False
            return scene.contact_pairs() <= base_contacts

        return check

    def _placed(self, name: str) -> pt.Placed:
        scene = self.scene
        so = scene.scene_objects[scene.object_index[name]]
        return pt.Placed(name, so.model, scene.free_qpos_adr[name], [])

    def _goal_names(self) -> set[str]:
        out = set()
        for p in self.task.goal:
            for n in (p.subject, p.target):
                if n and not self.task.object(n).fixture:
                    out.add(self._scene_name(n))
        return out

    def _layout(self) -> pt.Layout:
        """The table's movable objects (on the table; with whatever rests on them), its obstacles
        (fixtures and what they hold), the distractors, and the goal's paths."""
        scene, task = self.scene, self.task
        qpos = scene.mj_data.qpos
        by_name = {o.name: o for o in task.objects}

        def support(o: Any) -> Any:  # the object (or fixture) at the bottom of o's stack; None: the table
            while o.placement is not None and o.placement.on is not None:
                o = by_name[o.placement.on.split(".", 1)[0]]
            return o

        movable, obstacles = [], []
        worked = {p.subject for p in task.goal if p.is_joint}  # a door or drawer the goal opens or closes
        for o in task.objects:
            if o.fixture:
                obstacles.append(footprint(o.model(), *o.fixed_pose))
                if o.name in worked:
                    obstacles.append(pt.sweep_zone(obstacles[-1]))
            elif o.placement is not None and o.placement.on is None:
                riders = [r.name for r in task.objects if not r.fixture and r is not o and support(r) is o]
                movable.append(pt.Placed(o.name, o.model(), scene.free_qpos_adr[o.name], riders))
        goal = self._goal_names()
        paths = []
        for p in task.goal:
            if p.target and p.subject in by_name and p.target in by_name:
                a, b = (qpos[scene.free_qpos_adr[n]: scene.free_qpos_adr[n] + 2] if n in scene.free_qpos_adr
                        else np.array(by_name[n].fixed_pose[:2]) for n in (p.subject, p.target))
                paths.append((np.array(a), np.array(b)))
        table = pt.Table(movable, obstacles, REACHABLE, goal, self._checker())
        return pt.Layout(table, [self._placed(f"distractor_{k}") for k in range(len(self._distractor_kinds))],
                         DISTRACTOR_AREA, paths, scene.arena.top_z, *self._arm())

    def _arm(self) -> tuple[list[int], list[str], dict[str, int]]:
        scene = self.scene
        m = scene.mj_model
        adr = [int(a) for a in scene.robots[0]._ref_joint_pos_indexes]
        names = [m.joint(int(np.flatnonzero(m.jnt_qposadr == a)[0])).name for a in adr]
        return adr, names, dict(scene.free_qpos_adr)

    def _scene_name(self, name: str) -> str:
        """The scene object that plays the task's object ``name`` (itself here; a kitchen keeps one
        instance per kind of an object)."""
        return name

    def _bind(self, p: Any) -> BoundRelation | BoundJointState | BoundAway:
        scene = self.scene
        if p.name == "Away":
            key = f"{p.subject}.{p.region}" if p.region else self._scene_name(p.subject)
            return BoundAway(p, scene.frame_index[key], AWAY_PART if p.region else AWAY_OBJECT)
        if p.is_joint:
            part = self.task.object(p.subject).model().part(p.region)
            adr = scene.part_qpos_adr[f"{p.subject}.{p.region}"]
            return BoundJointState(p, adr, part.closed, part.opened, part.on_range)
        part, region = self.task.object(p.target).model().goal_region(p.region, p.name)
        frame = scene.frame_index[f"{p.target}.{part}" if part else self._scene_name(p.target)]
        idx = scene.object_index
        return BoundRelation(p, idx[self._scene_name(p.subject)], idx[self._scene_name(p.target)], frame,
                             np.array(region.center), np.array(region.half), table=region.table)

    @property
    def num_trials(self) -> int:
        return 0 if self.init_states is None else len(self.init_states)

    def sample_state(self, rng: np.random.Generator) -> np.ndarray:
        """A fresh collision-free scene drawn from ``rng`` (integration-state vector)."""
        joints = {f"{o.name}.{part}": q for o in self.task.objects for part, q in o.joints}
        return self.scene.compose_state({**sample_poses(self.task.objects, rng), **self._distractor_parks()}, joints)

    # ------------------------------------------------------------------ the runner's contract (gdbench.sim.contract)
    def restore_trial(self, options: dict[str, Any] | None = None) -> dict[str, Any]:
        """:meth:`reset` without building an observation (no camera is rendered); returns ``info``."""
        self._trial, state = reset_options(options, self.init_states, self.task.env_id)
        return self._start(state)

    def _start(self, state: np.ndarray | None) -> dict[str, Any]:
        """Restore ``state`` (a fresh scene from the env's RNG when None), apply the run's scene
        perturbations to a trial, and start an episode (``init_state_hash``: the state as given)."""
        if state is None:
            state = self.sample_state(self.np_random)
        state = np.asarray(state, dtype=np.float64)
        embed = self._embedding()
        self.scene.restore(state if embed is None else embed(state))
        self._init_hash = state_hash(state)
        self._after_restore()
        self._apply_perturbations()
        self._steps = 0
        return self._info(self._evaluate())

    def _after_restore(self) -> None:
        """What a family does once a state is restored, before perturbations (a kitchen casts its objects)."""

    def _upright_frame(self) -> np.ndarray:
        return self._renderer().upright(self.scene.mj_data, self.render_camera)

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()
        scene = getattr(self, "scene", None)
        if scene is not None:
            scene.close()

    def advance(self, action: np.ndarray) -> tuple[float, bool, bool, dict[str, Any]]:
        """One control step without building an observation: (reward, terminated, truncated, info)."""
        a = checked_action(action, self.action_dim, self.action_layout)
        self._control(np.clip(a, -1.0, 1.0))
        self._steps += 1
        truth = self._evaluate()
        success = all(truth.values())
        truncated = (not success) and self._steps >= self.max_episode_steps
        return (1.0 if success else 0.0), success, truncated, self._info(truth)

    def observe(self, cameras: tuple[str, ...] | None = None) -> dict[str, Any]:
        """The observation; ``cameras`` limits which images are rendered (default: all configured)."""
        scene = self.scene
        pos, rot = scene.eef_pose()
        quat = mat_to_quat(rot)
        obs: dict[str, Any] = {"state": self._robot_state(), "instruction": self.task.instruction}
        if self.privileged:
            opos, oquat = scene.frame_poses()
            idx = scene.object_index
            priv = {}
            for n in self.object_names:
                i = idx[self._scene_name(n)]
                priv[n] = np.concatenate([opos[i], oquat[i]])
            qpos = scene.mj_data.qpos
            for k in scene.part_keys:
                i = scene.frame_index[k]
                priv[k] = np.concatenate([opos[i], oquat[i], [qpos[scene.part_qpos_adr[k]]]])
            priv["eef"] = np.concatenate([pos, quat])
            obs["privileged"] = priv
        obs.update(self.render_views(self.cameras if cameras is None else cameras, depth=self.depth))
        return obs

    def render_views(self, cameras: tuple[str, ...] = CAMERAS, image_size: int | None = None,
                     depth: bool = False) -> dict[str, np.ndarray]:
        """Render ``cameras`` at ``image_size`` (default: the env's) without building an observation.

        Returns ``<camera>_image`` (uint8, raw orientation) and, with ``depth``, ``<camera>_depth``
        (metres). Reads the simulation state only; physics is never touched (used by recorders).
        """
        unknown = [c for c in cameras if c not in self.available_cameras]
        if unknown:
            raise ValueError(f"unknown camera(s) {unknown}; valid cameras: {', '.join(self.available_cameras)}")
        hw = self.image_hw if image_size is None else (int(image_size), int(image_size))
        r = self._renderer(hw)
        out: dict[str, np.ndarray] = {}
        for cam in cameras:
            out[f"{cam}_image"] = r.rgb(self.scene.mj_data, cam)
            if depth:
                out[f"{cam}_depth"] = r.depth(self.scene.mj_data, cam)
        return out

    demo_orientation = "raw"  # demo_frame's images: robosuite's raw orientation, as LIBERO's datasets store them

    def demo_frame(self, cameras: tuple[str, ...], image_size: int) -> dict[str, Any]:
        """What a demonstration stores per step: ``states`` (the full integration state), ``state``
        (the policy's state vector), and per camera ``_image`` and ``_depth`` (metres, raw
        orientation), ``_pose`` (camera to world, OpenCV axes, of the upright image) and ``_fovy``."""
        from gdbench.geometry import camera_to_world

        out: dict[str, Any] = {"states": self.scene.get_state(), "state": self.observe(cameras=())["state"]}
        out.update(self.render_views(tuple(cameras), image_size, depth=True))
        m, d = self.scene.mj_model, self.scene.mj_data
        for cam in cameras:
            i = m.camera(cam).id
            out[f"{cam}_depth"] = out[f"{cam}_depth"].astype(np.float32)
            out[f"{cam}_pose"] = camera_to_world(d.cam_xpos[i], d.cam_xmat[i])
            out[f"{cam}_fovy"] = float(m.cam_fovy[i])
        return out

    def eef_position(self) -> np.ndarray:
        """The end-effector's world position (for recorders)."""
        return np.asarray(self.scene.eef_pose()[0], dtype=np.float64)

    def state_hash(self) -> str:
        """Hash of the current full integration state (for determinism checks)."""
        return state_hash(self.scene.get_state())

    # ------------------------------------------------------------------ internals
    def _control(self, action: np.ndarray) -> None:
        """Apply one (checked, clipped) action for one control step."""
        self.scene.control_step(action)

    def _robot_state(self) -> np.ndarray:
        """The ``state`` vector as openpi's LIBERO client builds it (LIBERO's 8-D):
        ``concat(robot0_eef_pos, quat2axisangle(robot0_eef_quat), robot0_gripper_qpos)``, i.e. the
        grip site's position, the axis-angle of the hand *body's* quaternion (robosuite's formula,
        no sign canonicalisation) and the two finger joint positions."""
        scene = self.scene
        pos = scene.eef_pose()[0]
        rot = quat_xyzw_to_axis_angle(wxyz_to_xyzw(scene.hand_quat()))
        return np.concatenate([pos, rot, scene.gripper_qpos()])

    def _renderer(self, hw: tuple[int, int] | None = None) -> CameraRenderer:
        hw = hw or self.image_hw
        r = self._renderers.get(hw)
        if r is None:
            r = self._renderers[hw] = CameraRenderer(self.scene.mj_model, *hw)
        return r

    def _evaluate(self) -> dict[str, bool]:
        pos, quat = self.scene.frame_poses()
        snap = Snapshot(pos, quat, self.scene.contact_pairs(), self.scene.mj_data.qpos, self.scene.eef_pose()[0])
        return {b.predicate.text: b.holds(snap) for b in self.goal}

    def _info(self, truth: dict[str, bool]) -> dict[str, Any]:
        return {
            "success": all(truth.values()),
            "subgoals": truth,
            "trial": self._trial,
            "step": self._steps,
            "init_state_hash": self._init_hash,
        }
