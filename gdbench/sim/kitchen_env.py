"""``KitchenEnv``: a RoboCasa-style kitchen task as a Gymnasium environment (PandaOmron).

The task's kitchens (its :attr:`~gdbench.suites.kitchen.KitchenTask.scenes`) are built lazily, once
each, and kept: trial ``i`` restores its frozen state into the scene it is set in
(:meth:`KitchenTask.scene_of`). A fresh scene (``reset`` without a trial) uses the ``scene`` option
(default 0). Each kitchen holds one instance of every kind a task's object comes in (scene names
``obj__apple``, ``obj__lemon``, ...); a trial's state puts its kind (:meth:`KitchenTask.kinds_of`)
in the kitchen and the others on the floor behind the kitchen's wall, out of every camera's
sight, and the env casts the instance in the kitchen as the task's ``obj`` (predicates,
privileged poses, the instruction) whenever a state is restored.

Observation (``spaces.Dict``):

* ``state`` (16,) float64, RoboCasa's layout, equal to robosuite 1.5's own observables of the
  PandaOmron: ``robot0_base_to_eef_pos`` (3: the grip site's position) and
  ``robot0_base_to_eef_quat`` (4: the hand body's orientation, x y z w) in the frame of the base's
  centre site ``mobilebase0_center``, ``robot0_gripper_qpos`` (2), ``robot0_base_pos`` (3) and
  ``robot0_base_quat`` (4) of that centre site in the world; quaternions with w >= 0 as
  robosuite's ``mat2quat`` returns them;
* ``instruction`` (naming the trial's object), ``privileged`` (as :class:`GdbenchEnv`, poses in
  the world frame) and ``<camera>_image`` for ``robot0_agentview_left``, ``robot0_agentview_right``
  (fixed to the base) and ``robot0_eye_in_hand``, in robosuite's raw orientation.

Action: ``Box(-1, 1, (12,))`` in RoboCasa's order: base velocity (forward, side, yaw: 3), torso
lift (1), base mode (1: > 0 drives the base and holds the arm, otherwise the arm moves and the base
holds), end-effector position delta (3) and axis-angle rotation delta (3) (OSC_POSE in the base
frame, the scales of the Panda suites), gripper (1: -1 open, +1 close). Push buttons latch their
appliance's ``power`` part after each control step (see :mod:`gdbench.sim.kitchen`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, ClassVar

import mujoco
import numpy as np

from gdbench.catalogue import Geom, ObjectModel, Part, build_model
from gdbench.geometry import positive_w, wxyz_to_xyzw
from gdbench.sim import perturb as pt
from gdbench.sim.cameras import CameraRenderer
from gdbench.sim.env import GdbenchEnv, mat_to_quat, reset_options
from gdbench.sim.placement import DROP, Footprint, footprint
from gdbench.sim.scene import Arena, SceneObject, TableScene
from gdbench.suites.perturbations import Perturbation

if TYPE_CHECKING:
    from gdbench.suites.kitchen import KitchenTask

KITCHEN_CAMERAS = ("robot0_agentview_left", "robot0_agentview_right", "robot0_eye_in_hand")
# where the instances of an object's kinds a trial does not use wait: on the floor behind the
# kitchen's wall (which stands 3 cm behind the counter), in a row along it
PARK_X, PARK_Y0, PARK_STEP = 1.5, -3.0, 0.3
NOOP = np.array([0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0])
MAX_ATTEMPTS = 200


def _quat_xyzw(rot: np.ndarray) -> np.ndarray:
    """The (x, y, z, w) quaternion of a rotation matrix, w >= 0 (robosuite's ``mat2quat`` sign)."""
    return positive_w(wxyz_to_xyzw(mat_to_quat(rot)))


def restyle(model: ObjectModel, palette: dict) -> ObjectModel:
    """``model`` with every geom colour found in ``palette`` replaced (a kitchen style's cabinets)."""
    if not palette:
        return model

    def geoms(gs: tuple[Geom, ...]) -> tuple[Geom, ...]:
        return tuple(Geom(g.type, g.size, g.pos, palette.get(g.rgba, g.rgba), g.yaw, g.collide) for g in gs)

    parts = tuple(Part(p.name, p.joint, p.pos, p.axis, p.limits, p.closed, p.opened, geoms(p.geoms), p.handle,
                       p.handle_axis, p.damping, p.frictionloss, p.regions, p.on_range, p.stiffness, p.sets, p.mass)
                  for p in model.parts)
    return ObjectModel(model.kind, geoms(model.geoms), model.half_size, model.fixture, model.density, model.friction,
                       model.grasp, model.regions, model.description, parts)


def _instance(name: str, kind: str) -> str:
    """The scene name of the ``kind`` instance of the task's object ``name``."""
    return f"{name}__{kind}"


class KitchenEnv(GdbenchEnv):
    """A kitchen task; see the module docstring for the spaces."""

    available_cameras: ClassVar[tuple[str, ...]] = KITCHEN_CAMERAS
    action_dim: ClassVar[int] = 12
    action_layout: ClassVar[str] = "base 3, torso 1, base mode 1, eef position 3, eef rotation 3, gripper 1"
    state_dim: ClassVar[int] = 16
    render_camera: ClassVar[str] = "robot0_agentview_left"
    noop_action = NOOP
    view_cameras = ("robot0_agentview_left", "robot0_eye_in_hand")
    perturbed_cameras = ("robot0_agentview_left", "robot0_agentview_right")
    # robot_init on the PandaOmron: half the level's joint spread (at the full spread the expert failed
    # 3 of 12 kitchen trials, its arm starting far from the pose its plans reach into cabinets from)
    joint_std_scale = 0.5

    def __init__(self, task: KitchenTask, init_states: np.ndarray | None = None,
                 cameras: tuple[str, ...] | list[str] = KITCHEN_CAMERAS, image_size: int | tuple[int, int] = 128,
                 depth: bool = False, privileged: bool = False, render_mode: str | None = None,
                 perturbations: tuple[Perturbation, ...] | list[Perturbation | str] = ()) -> None:
        if not task.scenes:
            raise ValueError(f"{task.suite}/{task.name} is not a kitchen task (it has no scenes)")
        self.kitchen_task = task
        self._built: dict[int, TableScene] = {}
        self._cast: dict[tuple, tuple[KitchenTask, dict[str, str], list]] = {}
        self._scene_index = 0
        first = task.for_trial(0)
        self._instances = {o.name: _instance(o.name, o.kind) for o in first.objects if not o.fixture}
        super().__init__(first, init_states=None, cameras=cameras, image_size=image_size, depth=depth,
                         privileged=privileged, render_mode=render_mode, perturbations=perturbations)
        self._built[0] = self.scene
        self._cast[(0, tuple(sorted(task.kinds_of(0).items())))] = (self.task, dict(self._instances), self.goal)
        if init_states is not None:
            init_states = np.asarray(init_states, dtype=np.float64)
            if init_states.ndim != 2 or init_states.shape[1] != self._frozen_state_size():
                raise ValueError(
                    f"init states of {task.suite}/{task.name} have shape {init_states.shape}; this scene's "
                    f"state has {self.scene.state_size()} values (regenerate with `gdbench plan --write`)")
        self.init_states = init_states

    # ------------------------------------------------------------------ scenes
    def _make_scene(self, task: KitchenTask) -> TableScene:
        k = task.kitchen
        kinds = dict(self.kitchen_task.variants)
        objs = []
        for o in task.objects:
            if o.fixture:
                objs.append(SceneObject(o.name, restyle(o.model(), k.style.palette), o.fixed_pose))
            else:  # one instance of each of its kinds
                objs += [SceneObject(_instance(o.name, kind), restyle(build_model(kind), k.style.palette), None)
                         for kind in dict.fromkeys(kinds.get(o.name, (o.kind,)))]
        depth, length, height = k.counter
        return TableScene(tuple(objs) + self._distractor_objects(), arena=Arena(robot="PandaOmron", top_z=height, full_size=(depth, length, 0.05),
                                            kitchen=k.style))

    def use_scene(self, index: int) -> None:
        """Switch to kitchen scene ``index`` (built on first use, then kept)."""
        n = len(self.kitchen_task.scenes)
        if not 0 <= index < n:
            raise ValueError(f"scene must be an integer in [0, {n - 1}], got {index!r}")
        if index not in self._built:
            self._built[index] = self._make_scene(self.kitchen_task.scenes[index])
        self.scene = self._built[index]
        self._scene_index = index
        self._use_kinds({o.name: o.kind for o in self.task.objects if not o.fixture})

    def _use_kinds(self, kinds: dict[str, str]) -> None:
        """Cast the current scene's instances of ``kinds`` (object name -> kind) as the task's objects."""
        key = (self._scene_index, tuple(sorted(kinds.items())))
        if key not in self._cast:
            self.task = self.kitchen_task.for_kinds(self._scene_index, kinds)
            self._instances = {name: _instance(name, kind) for name, kind in kinds.items()}
            self._cast[key] = (self.task, dict(self._instances), [self._bind(p) for p in self.task.goal])
        self.task, self._instances, self.goal = self._cast[key]

    def _scene_name(self, name: str) -> str:
        return self._instances.get(name, name)

    def _parked(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Poses of the instances the current task does not use: in a row on the floor behind the
        kitchen's wall, out of every camera's sight."""
        used = set(self._instances.values())
        out = {}
        for j, so in enumerate(o for o in self.scene.scene_objects if o.fixed_pose is None):
            if so.name not in used:
                out[so.name] = (np.array([PARK_X, PARK_Y0 + PARK_STEP * j, -so.model.bottom + DROP]),
                                np.array([1.0, 0.0, 0.0, 0.0]))
        return out

    def _cast_from_state(self) -> None:
        """Which instance of each movable object the restored state uses: the one not parked."""
        qpos = self.scene.mj_data.qpos
        kinds = {}
        for name, kind_list in self.kitchen_task.variants:
            here = [k for k in dict.fromkeys(kind_list)
                    if qpos[self.scene.free_qpos_adr[_instance(name, k)]] < PARK_X - 0.5]
            if len(here) != 1:
                raise ValueError(f"the state has {len(here)} instances of {name!r} in the kitchen "
                                 f"({', '.join(here) or 'none'}); it must have one of {', '.join(kind_list)}")
            kinds[name] = here[0]
        self._use_kinds(kinds)

    @property
    def scene_index(self) -> int:
        return self._scene_index

    def sample_state(self, rng: np.random.Generator, trial: int | None = None) -> np.ndarray:
        """A fresh scene from ``rng``: the trial's kitchen (or the current one), the object at a
        random spot of its region, the robot a few centimetres from its stand."""
        if trial is not None:
            self.use_scene(self.kitchen_task.scene_of(trial))
            self._use_kinds(self.kitchen_task.kinds_of(trial))
        task, scene = self.task, self.scene
        k = task.kitchen
        poses = {self._scene_name(n): p for n, p in self._sample_objects(task, rng).items()}
        poses.update(self._parked())
        joints = {f"{o.name}.{part}": q for o in task.objects for part, q in o.joints}
        base = (-k.back + float(rng.uniform(-k.jitter, k.jitter)), k.robot_y + float(rng.uniform(-k.jitter, k.jitter)), 0.0)
        return scene.compose_state(poses, joints, base=base)

    def _sample_objects(self, task: KitchenTask, rng: np.random.Generator) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        top = task.kitchen.counter[2]
        fixtures = {o.name: o for o in task.objects if o.fixture}
        placed = []
        out = {}
        for o in task.objects:
            if o.fixture:
                continue
            m = o.model()
            base, region_name = o.placement.on.split(".", 1)
            f = fixtures[base]
            fm = f.model()
            region = fm.regions[region_name]
            fx, fy, fyaw = f.fixed_pose
            c, s = math.cos(fyaw), math.sin(fyaw)
            xmin, xmax, ymin, ymax = m.xy_bounds
            r = max(abs(xmin), abs(xmax), abs(ymin), abs(ymax))
            depth, across = o.placement.area or (None, None)
            room = (max(region.half[0] - r, 0.0) * 0.8, max(region.half[1] - r, 0.0) * 0.8)
            for _ in range(MAX_ATTEMPTS):
                # anywhere in the region clear of its walls, or the declared part of it (depth behind
                # its front face, across from its centre line)
                if depth is None:
                    lx = region.center[0] + float(rng.uniform(-room[0], room[0]))
                else:
                    lx = region.center[0] - region.half[0] + float(rng.uniform(depth[0], depth[1]))
                if across is None:
                    ly = region.center[1] + float(rng.uniform(-room[1], room[1]))
                else:
                    ly = region.center[1] + float(rng.uniform(across[0], across[1]))
                lo, hi = o.placement.yaw
                yaw = fyaw + (float(rng.uniform(lo, hi)) if hi > lo else lo)
                x, y = fx + c * lx - s * ly, fy + s * lx + c * ly
                fp = footprint(m, x, y, yaw)
                if not any(fp.overlaps(other) for other in placed):
                    break
            else:
                raise RuntimeError(f"no free spot for {o.name!r} in {o.placement.on} ({task.name})")
            placed.append(fp)
            floor = top + (0.0 if region.table else (-fm.bottom + region.center[2] - region.half[2]))
            out[o.name] = (np.array([x, y, floor - m.bottom + DROP]),
                           np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]))
        return out

    # ------------------------------------------------------------------ gymnasium API
    def restore_trial(self, options: dict[str, Any] | None = None) -> dict[str, Any]:
        options = dict(options or {})
        scene = options.pop("scene", None)
        trial, state = reset_options(options, self.init_states, self.kitchen_task.env_id)
        if trial is not None:
            if scene is not None and scene != self.kitchen_task.scene_of(trial):
                raise ValueError(f"trial {trial} is set in scene {self.kitchen_task.scene_of(trial)}, not {scene}")
            self.use_scene(self.kitchen_task.scene_of(trial))
        elif scene is not None:
            if isinstance(scene, bool) or not isinstance(scene, (int, np.integer)):
                raise ValueError(f"scene must be an integer, got {scene!r}")
            self.use_scene(int(scene))
        self._trial = trial
        return self._start(state)

    def _after_restore(self) -> None:
        self._cast_from_state()

    # ------------------------------------------------------------------ perturbations
    def _task_kinds(self) -> set[str]:
        return {k for _, kinds in self.kitchen_task.variants for k in kinds} | {o.kind for o in self.task.objects}

    def _layout(self) -> pt.Layout:
        """The trial's object on its fixture region (shifted inside the region, or on the counter clear
        of every fixture when the region is a counter patch), the fixtures as obstacles, distractors on
        the counter within reach of where the robot stands, the path to the goal's region."""
        scene, task = self.scene, self.task
        k = task.kitchen
        depth, length, top = k.counter
        qpos = scene.mj_data.qpos
        fixtures = {o.name: o for o in task.objects if o.fixture}
        prints = {n: footprint(o.model(), *o.fixed_pose) for n, o in fixtures.items()}
        movable, region_of, mirror_of = [], {}, {}
        support = None
        counter = (-depth / 2 + 0.04, depth / 2 - 0.04, -length / 2, length / 2)
        for o in task.objects:
            if o.fixture or o.placement is None or o.placement.on is None:
                continue
            name = self._scene_name(o.name)
            model = scene.scene_objects[scene.object_index[name]].model
            movable.append(pt.Placed(name, model, scene.free_qpos_adr[name], []))
            base, region_name = o.placement.on.split(".", 1)
            region = fixtures[base].model().regions[region_name]
            fx, fy, fyaw = fixtures[base].fixed_pose
            c, s = math.cos(fyaw), math.sin(fyaw)
            room = (max(region.half[0], 0.0), max(region.half[1], 0.0))

            def local(x: float, y: float, fx: float = fx, fy: float = fy, c: float = c, s: float = s) -> tuple[float, float]:
                return c * (x - fx) + s * (y - fy), -s * (x - fx) + c * (y - fy)

            if region.table:
                region_of[name] = lambda fp, b=counter: pt.inside(fp, b)
            else:
                support = base

                def in_room(fp: Any, region: Any = region, room: tuple = room, model: Any = model, local: Any = local) -> bool:
                    lx, ly = local(fp.cx, fp.cy)
                    xmin, xmax, ymin, ymax = model.xy_bounds
                    r = max(abs(xmin), abs(xmax), abs(ymin), abs(ymax))
                    return (abs(lx - region.center[0]) <= room[0] - r and abs(ly - region.center[1]) <= room[1] - r)

                region_of[name] = in_room

            def mirror(n: str, x: float, y: float, region: Any = region, local: Any = local, fx: float = fx,
                       fy: float = fy, c: float = c, s: float = s) -> tuple[float, float]:
                # left for right across the region's centre line, at the same depth (mirrored in depth
                # too, an orange went to the back of the basin and the expert missed it)
                lx, ly = local(x, y)
                mx, my = lx, 2 * region.center[1] - ly
                return fx + c * mx - s * my, fy + s * mx + c * my

            mirror_of[name] = mirror
        obstacles = [fp for n, fp in prints.items() if n != support]
        goal = self._goal_names()
        paths, targets = [], []
        bpos = scene.base_pose()[0]
        for p in task.goal:
            if not p.target or p.target not in fixtures or p.is_joint or p.name == "Away":
                continue
            _, region = fixtures[p.target].model().goal_region(p.region, p.name)
            fx, fy, fyaw = fixtures[p.target].fixed_pose
            c, s = math.cos(fyaw), math.sin(fyaw)
            rx, ry = region.center[0], region.center[1]
            tx, ty = fx + c * rx - s * ry, fy + s * rx + c * ry
            targets.append(Footprint(tx, ty, region.half[0], region.half[1], fyaw))
            a = self._scene_name(p.subject)
            if a in scene.free_qpos_adr:
                adr = scene.free_qpos_adr[a]
                paths.append((qpos[adr: adr + 2].copy(), np.array([tx, ty])))
        # a worked fixture's door or drawer moves over the counter in front of it: kept clear (without it,
        # three distractors failed the expert on CloseSingleDoor and CloseDoubleDoor: the door met one)
        targets += [pt.sweep_zone(prints[p.subject]) for p in task.goal if p.is_joint and p.subject in prints]
        table = pt.Table(movable, obstacles + targets, counter, goal, self._checker(), region_of,
                         (lambda n, x, y: mirror_of[n](n, x, y)) if mirror_of else None)
        # the distractors' checks treat the goal's target regions as goal objects (kept clear)
        area = (-depth / 2 + 0.05, depth / 2 - 0.05, float(bpos[1]) - 0.55, float(bpos[1]) + 0.55)
        distractors = [self._placed(f"distractor_{j}") for j in range(len(self._distractor_kinds))]
        return pt.Layout(table, distractors, area, paths, top, *self._arm())

    def _info(self, truth: dict[str, bool]) -> dict[str, Any]:
        info = super()._info(truth)
        info["scene"] = self.task.kitchen.scene
        return info

    # ------------------------------------------------------------------ robot
    def _control(self, action: np.ndarray) -> None:
        base, torso, mode = action[0:3], action[3:4], action[4]
        arm = action[5:11].copy()
        if mode > 0:
            arm[:] = 0.0  # base mode: the arm holds its pose while the base drives
        else:
            base = np.zeros(3)
        self.scene.control_step(np.concatenate([arm, torso, base, action[11:12]]))
        self._latch_buttons()

    def _buttons(self) -> list[tuple[int, float, float, int, int, float]]:
        """This scene's push buttons: (button qpos address, its released and pressed positions, the
        latched part's qpos and dof addresses, the value a press sets it to)."""
        scene = self.scene
        cached = getattr(scene, "_gdbench_buttons", None)
        if cached is None:
            m = scene.mj_model
            cached = []
            for o in self.task.objects:
                for part in o.model().parts:
                    if part.sets is None:
                        continue
                    target, value = part.sets
                    adr = scene.part_qpos_adr[f"{o.name}.{target}"]
                    jid = int(np.flatnonzero(m.jnt_qposadr == adr)[0])
                    cached.append((scene.part_qpos_adr[f"{o.name}.{part.name}"], part.closed, part.opened,
                                   adr, int(m.jnt_dofadr[jid]), value))
            scene._gdbench_buttons = cached
        return cached

    def _latch_buttons(self) -> None:
        """A button pressed past half its travel sets its appliance's power part (and stops it there)."""
        scene = self.scene
        d = scene.mj_data
        changed = False
        for button, released, pressed, adr, dof, value in self._buttons():
            if (d.qpos[button] - released) / (pressed - released) >= 0.5 and d.qpos[adr] != value:
                d.qpos[adr] = value
                d.qvel[dof] = 0.0
                changed = True
        if changed:
            mujoco.mj_kinematics(scene.mj_model, d)

    def _robot_state(self) -> np.ndarray:
        """The 16-D state as robosuite 1.5's PandaOmron observables compute it: ``base_to_eef_pos``
        (grip site in the base centre site's frame), ``base_to_eef_quat`` (hand body in that frame),
        ``gripper_qpos``, ``base_pos`` and ``base_quat`` (the centre site in the world); quaternions
        x y z w with w >= 0 as robosuite's ``mat2quat`` returns them (gdbench in float64, robosuite
        in float32)."""
        scene = self.scene
        bpos, brot = scene.base_pose()
        rel_pos = brot.T @ (scene.eef_pose()[0] - bpos)
        rel_quat = _quat_xyzw(brot.T @ scene.hand_rotation())
        return np.concatenate([rel_pos, rel_quat, scene.gripper_qpos(), bpos, _quat_xyzw(brot)])

    # ------------------------------------------------------------------ rendering
    def _renderer(self, hw: tuple[int, int] | None = None) -> CameraRenderer:
        hw = hw or self.image_hw
        key = (self._scene_index, hw)
        r = self._renderers.get(key)  # type: ignore[call-overload]
        if r is None:
            r = self._renderers[key] = CameraRenderer(self.scene.mj_model, *hw)  # type: ignore[index]
        return r

    def close(self) -> None:
        others = [scene for scene in self._built.values() if scene is not self.scene]
        super().close()  # the renderers and the current scene
        for scene in others:
            scene.close()
        self._built.clear()
