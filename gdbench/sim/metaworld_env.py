"""Meta-World (the ``metaworld`` package, v3 tasks) as a gdbench suite family.

A suite file with ``family = "metaworld"`` lists tasks by their Meta-World env name
(``env = "reach-v3"``). Each task is one :class:`MetaWorldTaskEnv`: the package's own Sawyer
environment with the goal observable (as in MT10/MT50), a 4-D action (end-effector delta x y z,
gripper), the 39-D state observation, success from the environment's ``success`` signal and
a 500-step budget (the package's ``max_path_length``).

Trial ``i`` of a task starts from the configuration (object and goal positions, the package's
``rand_vec``) that the package's own task sampling draws with the seed
:func:`gdbench.seeding.trial_seed` ``(suite, task, i)``: ``env.seed(seed)`` then a seeded
reset. The vectors are frozen in ``suites/init_states/<suite>/<task>.npz`` with content hashes
like the other suites, so ``gdbench plan --verify`` regenerates and compares them.

Cameras (``corner``, ``corner2``, ``corner3``, ``corner4``, ``topview``, ``behindGripper``,
``gripperPOV``, and ``corner2_lerobot``: corner2 where LeRobot's Meta-World env puts it) are
rendered only when a policy asks for them, in the same raw (bottom row first) orientation as the
LIBERO-style suites.
"""

from __future__ import annotations

import contextlib
import copy
import pickle
from collections.abc import Iterator
from typing import Any, ClassVar

import mujoco
import numpy as np
from gymnasium import spaces

from gdbench.errors import FamilyError, UnknownNameError
from gdbench.sim import perturb as pt
from gdbench.sim.contract import TaskEnv
from gdbench.sim.env import checked_action, reset_options
from gdbench.sim.scene import state_hash
from gdbench.suites.perturbations import Perturbation, check_family, perturbation_rng, perturbation_set

CAMERAS = ("corner", "corner2", "corner3", "corner4", "topview", "behindGripper", "gripperPOV",
           "corner2_lerobot")
# LeRobot's Meta-World env (lerobot.envs.metaworld, 0.6.1) moves corner2 to this position before it renders
# (its orientation kept) and renders with the package's quality; "corner2_lerobot" is that view, rendered
# without changing the model for anything else
LEROBOT_CORNER2_POS = (0.75, 0.075, 0.7)
VIEW_CAMERAS = ("behindGripper", "topview")  # what videos and recordings show (upright as the package defines them)
STATE_DIM = 39
ACTION_DIM = 4
NOOP = np.zeros(ACTION_DIM)
INSTRUCTION_CHARSET = "".join(chr(c) for c in range(32, 127))
FIXED_CAMERAS = ("corner", "corner2", "corner3", "corner4", "topview")  # what the camera axis moves
TABLE_XY = (-0.45, 0.45, 0.4, 0.9)  # where a shifted object or goal may stand (x min, max, y min, max)
TABLE_Z = 0.0
# robot_init: the hand's start offset by N(0, joint_std_rad x ARM_LEVER_M) per axis (1.25 / 2.5 / 5 cm).
# Meta-World's scripted policies are reactive state machines that are sensitive to where the hand
# starts (door-open failed trials after 3 cm offsets): at 0.5 m the expert solved 93% of the large
# level (100 trials), at 0.25 m 96% (200), which keeps the level a test of the policy, not the expert.
ARM_LEVER_M = 0.25
# object_shift: the level's distance x SHIFT_SCALE (2.25 / 4.5 cm): Meta-World's placement regions are
# 10-20 cm (LIBERO's are a few cm) and at the full 6 cm the expert solved 94% of the medium level
SHIFT_SCALE = 0.75
MIN_GOAL_DISTANCE = 0.15  # pick-place's reset redraws until object and goal are this far apart (frozen: never)


class MetaWorldError(FamilyError):
    """Meta-World is not installed, or a task names an env it does not have."""


def _metaworld() -> Any:
    try:
        import metaworld  # noqa: F401
        from metaworld import env_dict
    except ImportError as e:
        raise MetaWorldError(f"the Meta-World suites need the 'metaworld' package ({e}); "
                             f"install it with: pip install metaworld==3.1.1") from None
    return env_dict


def env_names() -> list[str]:
    """Every Meta-World v3 env name the installed package has."""
    return list(_metaworld().ALL_V3_ENVIRONMENTS)


def env_class(name: str) -> type:
    envs = _metaworld().ALL_V3_ENVIRONMENTS
    if name not in envs:
        raise UnknownNameError("Meta-World env", name, list(envs))
    return envs[name]


def _task_kwargs(name: str) -> dict[str, Any]:
    kwargs = dict(_metaworld().ML1_ARGS_KWARGS[name]["kwargs"])
    kwargs.pop("task_id", None)
    return kwargs


def sample_rand_vec(name: str, seed: int, env: Any = None) -> np.ndarray:
    """The configuration the package's task sampling draws for ``seed`` (its seeded reset)."""
    own = env is None
    env = env or env_class(name)()
    try:
        env._freeze_rand_vec = False
        env._set_task_called = True
        env.seeded_rand_vec = True
        env.seed(int(seed))
        env.reset()
        return np.array(env._last_rand_vec, dtype=np.float64)
    finally:
        if own:
            env.close()


def generate_rand_vecs(name: str, seeds: list[int]) -> np.ndarray:
    env = env_class(name)()
    try:
        return np.stack([sample_rand_vec(name, s, env) for s in seeds])
    finally:
        env.close()


class MetaWorldTaskEnv(TaskEnv):
    """One Meta-World task with frozen trials, following the same contract as ``GdbenchEnv``.
    ``privileged`` is accepted for ``gym.make`` and always true: the 39-D state already holds the
    object and goal positions (there is no separate ``privileged`` entry)."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 80}
    view_cameras = VIEW_CAMERAS
    noop_action = NOOP
    privileged = True

    def __init__(self, task: Any, init_states: np.ndarray | None = None, cameras: tuple[str, ...] | list[str] = (),
                 image_size: int | tuple[int, int] = 128, depth: bool = False, privileged: bool = True,
                 render_mode: str | None = None,
                 perturbations: tuple[Perturbation, ...] | list[Perturbation | str] = ()) -> None:
        unknown = [c for c in cameras if c not in CAMERAS]
        if unknown:
            raise ValueError(f"unknown camera(s) {unknown}; Meta-World cameras: {', '.join(CAMERAS)}")
        self._set_render_mode(render_mode)
        perts = perturbation_set(perturbations)
        check_family(perts, task.family, task.suite)
        self.perturbations = tuple(p for p in perts if p.kind == "scene")
        self._detail: dict[str, dict[str, Any]] = {}
        self.task = task
        self.cameras = tuple(cameras)
        h, w = (image_size, image_size) if isinstance(image_size, int) else image_size
        self.image_hw = (int(h), int(w))
        self.depth = bool(depth)
        self.max_episode_steps = task.settle_steps + task.max_steps
        self._cls = env_class(task.env)
        self._kwargs = _task_kwargs(task.env)
        self.mw = self._cls()
        self._originals = pt.ModelOriginals(self.mw.model) if self.perturbations else None
        self._hand_init = np.array(self.mw.hand_init_pos, dtype=np.float64)
        self._corner2_pos = self.mw.model.cam_pos[
            mujoco.mj_name2id(self.mw.model, mujoco.mjtObj.mjOBJ_CAMERA, "corner2")].copy()
        if self.max_episode_steps > self.mw.max_path_length:
            raise ValueError(f"{task.suite}/{task.name}: a budget of {self.max_episode_steps} steps exceeds "
                             f"Meta-World's max_path_length {self.mw.max_path_length}")
        if init_states is not None:
            init_states = np.asarray(init_states, dtype=np.float64)
            if init_states.ndim != 2:
                raise ValueError(f"init states of {task.suite}/{task.name} have shape {init_states.shape}")
        self.init_states = init_states
        self.action_space = spaces.Box(-1.0, 1.0, (ACTION_DIM,), dtype=np.float32)
        obs: dict[str, spaces.Space] = {
            "state": spaces.Box(-np.inf, np.inf, (STATE_DIM,), dtype=np.float64),
            "instruction": spaces.Text(max_length=512, min_length=1, charset=INSTRUCTION_CHARSET),
        }
        for cam in self.cameras:
            obs[f"{cam}_image"] = spaces.Box(0, 255, (*self.image_hw, 3), dtype=np.uint8)
            if self.depth:
                obs[f"{cam}_depth"] = spaces.Box(0.0, np.inf, (*self.image_hw, 1), dtype=np.float32)
        self.observation_space = spaces.Dict(obs)
        self._renderers: dict[tuple[int, int], Any] = {}
        self._package_renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self._offsamples = int(self.mw.model.vis.quality.offsamples)  # before a fast renderer zeroes it
        self._obs = np.zeros(STATE_DIM)
        self._success = False
        self._steps = 0
        self._trial: int | None = None
        self._init_hash = ""
        self._sampler: Any = None  # the env sample_state draws with

    # ------------------------------------------------------------------ set-up
    @property
    def num_trials(self) -> int:
        return 0 if self.init_states is None else len(self.init_states)

    def _set_config(self, rand_vec: np.ndarray) -> None:
        from metaworld.types import Task

        data = {**self._kwargs, "rand_vec": np.asarray(rand_vec, dtype=np.float64), "env_cls": self._cls,
                "partially_observable": False}
        # the package's own task format (a pickle it reads back); built here from plain numbers
        self.mw.set_task(Task(env_name=self.task.env, data=pickle.dumps(data)))

    def sample_state(self, rng: np.random.Generator) -> np.ndarray:
        """A new scene (the configuration the package's task sampling draws for a seed from ``rng``), as trials
        are drawn; by an env of its own, so the trial this env holds is untouched (demos draw their scenes so)."""
        if self._sampler is None:
            self._sampler = self._cls()
        return sample_rand_vec(self.task.env, int(rng.integers(2**31)), self._sampler)

    # ------------------------------------------------------------------ the runner's contract (gdbench.sim.contract)
    def restore_trial(self, options: dict[str, Any] | None = None) -> dict[str, Any]:
        """Start a trial (``{"trial": i}``), a given configuration (``{"state": rand_vec}``) or a
        fresh one drawn from the env's seed; no camera is rendered. Returns ``info``."""
        self._trial, state = reset_options(options, self.init_states, self.task.env_id)
        if state is None:
            state = sample_rand_vec(self.task.env, int(self.np_random.integers(2**31)))
        self._init_hash = state_hash(np.asarray(state, dtype=np.float64))
        self._detail = {}
        config = self._perturbed_config(np.asarray(state, dtype=np.float64))
        self._set_config(config)
        obs, _ = self.mw.reset()
        self.mw.hand_init_pos = self._hand_init.copy()
        self._obs = np.asarray(obs, dtype=np.float64)
        self._perturb_visuals()
        self._steps = 0
        self._success = False
        return self._info()

    def _upright_frame(self) -> np.ndarray:
        return self._renderer().upright(self.mw.data, "corner")

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()
        for pr in self._package_renderers.values():
            pr.close()
        self._package_renderers.clear()
        for mw in (getattr(self, "mw", None), getattr(self, "_sampler", None)):
            if mw is not None:
                mw.close()

    def advance(self, action: np.ndarray) -> tuple[float, bool, bool, dict[str, Any]]:
        """One control step: (reward, terminated on success, truncated at the budget, info)."""
        a = checked_action(action, ACTION_DIM, "dx dy dz, gripper")
        obs, reward, _, _, mw_info = self.mw.step(np.clip(a, -1.0, 1.0).astype(np.float32))
        self._obs = np.asarray(obs, dtype=np.float64)
        self._steps += 1
        self._success = bool(mw_info.get("success", 0.0) > 0.5)
        truncated = (not self._success) and self._steps >= self.max_episode_steps
        return float(reward), self._success, truncated, self._info()

    def observe(self, cameras: tuple[str, ...] | None = None) -> dict[str, Any]:
        obs: dict[str, Any] = {"state": self._obs.copy(), "instruction": self.task.instruction}
        obs.update(self.render_views(self.cameras if cameras is None else cameras, depth=self.depth))
        return obs

    def render_views(self, cameras: tuple[str, ...] = VIEW_CAMERAS, image_size: int | None = None,
                     depth: bool = False) -> dict[str, np.ndarray]:
        """Render ``cameras`` without building an observation (for recorders; physics untouched)."""
        unknown = [c for c in cameras if c not in CAMERAS]
        if unknown:
            raise ValueError(f"unknown camera(s) {unknown}; Meta-World cameras: {', '.join(CAMERAS)}")
        r = self._renderer(self.image_hw if image_size is None else (int(image_size), int(image_size)))
        out: dict[str, np.ndarray] = {}
        for cam in cameras:
            if cam == "corner2_lerobot":
                if depth:
                    raise ValueError("corner2_lerobot has no depth (LeRobot's Meta-World env renders none)")
                out[f"{cam}_image"] = self._lerobot_view(image_size)
                continue
            out[f"{cam}_image"] = r.rgb(self.mw.data, cam)
            if depth:
                out[f"{cam}_depth"] = r.depth(self.mw.data, cam)
        return out

    def _lerobot_view(self, image_size: int | None) -> np.ndarray:
        """corner2 as LeRobot's Meta-World env renders it: at its position, with the package's own render
        quality (MuJoCo's default scene options: sites, shadows, skybox and multisampling, which gdbench's
        fast renders switch off), in gdbench's raw orientation (bottom row first)."""
        hw = self.image_hw if image_size is None else (int(image_size), int(image_size))
        r = self._package_renderers.get(hw)
        m = self.mw.model
        if r is None:
            m.vis.global_.offwidth = max(m.vis.global_.offwidth, hw[1])
            m.vis.global_.offheight = max(m.vis.global_.offheight, hw[0])
            fast = m.vis.quality.offsamples
            m.vis.quality.offsamples = self._offsamples  # the package's, read when the context is made
            try:
                r = self._package_renderers[hw] = mujoco.Renderer(m, *hw)
            finally:
                m.vis.quality.offsamples = fast
        with self._lerobot_corner2():
            r.update_scene(self.mw.data, camera="corner2")
            return np.ascontiguousarray(r.render()[::-1])

    @contextlib.contextmanager
    def _lerobot_corner2(self) -> Iterator[None]:
        """corner2 at LeRobot's position (moved by as much as a camera perturbation moved corner2), for one
        render: the camera's pose is recomputed (``mj_camlight``, no physics) and restored after it."""
        m, d = self.mw.model, self.mw.data
        cid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "corner2")
        saved = m.cam_pos[cid].copy()
        m.cam_pos[cid] = np.asarray(LEROBOT_CORNER2_POS) + (saved - self._corner2_pos)
        mujoco.mj_camlight(m, d)
        try:
            yield
        finally:
            m.cam_pos[cid] = saved
            mujoco.mj_camlight(m, d)

    def eef_position(self) -> np.ndarray:
        return np.asarray(self.mw.tcp_center, dtype=np.float64)

    def state_hash(self) -> str:
        """Hash of MuJoCo's full integration state (for determinism checks)."""
        m, d = self.mw.model, self.mw.data
        size = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_INTEGRATION)
        buf = np.empty(size, dtype=np.float64)
        mujoco.mj_getState(m, d, buf, mujoco.mjtState.mjSTATE_INTEGRATION)
        return state_hash(buf)

    # ------------------------------------------------------------------ perturbations
    def perturbation_detail(self) -> dict[str, dict[str, Any]]:
        """What the scene perturbations did on the current trial, keyed by ``axis=level`` (JSON-safe)."""
        return copy.deepcopy(self._detail)

    def _rng(self, p: Perturbation) -> np.random.Generator:
        assert self._trial is not None
        return perturbation_rng(self.task.suite, self.task.name, self._trial, p.axis, p.level)

    def _perturbed_config(self, rand_vec: np.ndarray) -> np.ndarray:
        """The trial's configuration with ``object_shift`` applied (the object's x, y moved
        ``shift_m`` x SHIFT_SCALE in a direction drawn per trial; ``swap``: the object mirrored across
        its placement region), and the hand's start moved for ``robot_init`` (Meta-World's Sawyer is
        driven by a mocap weld, which pulls joint offsets back: the hand's start is offset instead,
        N(0, joint_std_rad x ARM_LEVER_M) per axis inside the hand's bounds)."""
        if self._trial is None:
            return rand_vec
        out = rand_vec.copy()
        mw = self.mw
        for p in self.perturbations:
            rng = self._rng(p)
            if p.axis == "object_shift":
                region = (mw._random_reset_space.low, mw._random_reset_space.high)  # the task's own placement box
                self._detail[p.key] = _shift_config(out, p.params, rng, region)
            elif p.axis == "robot_init":
                std = float(p.params["joint_std_rad"]) * ARM_LEVER_M
                lo, hi = np.asarray(mw.hand_low, dtype=np.float64), np.asarray(mw.hand_high, dtype=np.float64)
                new = np.clip(self._hand_init + rng.normal(0.0, std, 3), lo, hi)
                mw.hand_init_pos = new
                self._detail[p.key] = {"hand_offset_m": pt._r(new - self._hand_init), "hand_start": pt._r(new),
                                       "hand_std_m": round(std, 4)}
        for p in self.perturbations:
            if p.axis in ("object_shift", "robot_init"):
                self._detail[p.key]["perturbed_config_hash"] = state_hash(out)
        return out

    def _perturb_visuals(self) -> None:
        if self._originals is None:
            return
        self._originals.restore()
        m, d = self.mw.model, self.mw.data
        mujoco.mj_camlight(m, d)
        if self._trial is None:
            return
        m, d = self.mw.model, self.mw.data
        for p in self.perturbations:
            if p.axis == "camera":
                self._detail[p.key] = pt.move_cameras(m, d, FIXED_CAMERAS, p.params, self._rng(p), TABLE_Z)
            elif p.axis == "lighting":
                self._detail[p.key] = pt.relight(m, p.params, self._rng(p))

    # ------------------------------------------------------------------ internals
    def _renderer(self, hw: tuple[int, int] | None = None) -> Any:
        from gdbench.sim.cameras import CameraRenderer

        hw = hw or self.image_hw
        r = self._renderers.get(hw)
        if r is None:
            r = self._renderers[hw] = CameraRenderer(self.mw.model, *hw)
            r.option.geomgroup[0] = 1  # Meta-World's visible geoms are in group 0
        return r

    def _info(self) -> dict[str, Any]:
        return {"success": self._success, "subgoals": {"success": self._success}, "trial": self._trial,
                "step": self._steps, "init_state_hash": self._init_hash}


def _shift_config(vec: np.ndarray, params: Any, rng: np.random.Generator, region: tuple[np.ndarray, np.ndarray]
                  ) -> dict[str, Any]:
    """Apply ``object_shift`` to a Meta-World configuration vector in place and return the detail.

    The vector holds the object's x, y at 0:2 (the task's one movable object, or its fixture: the
    door, drawer, button or window) and, in reach / push / pick-place / peg-insert, the goal at 3:5.
    Only the object moves: the goal is a target place (peg-insert's box is a fixture), not a
    movable object. ``region`` is the task's own placement box (Meta-World's reset space), which
    ``swap`` mirrors the object across, as the kitchens' swap does."""
    has_goal = len(vec) >= 6
    orig = vec[0:2].copy()

    def ok(v: np.ndarray) -> bool:
        x0, x1, y0, y1 = TABLE_XY
        inside = x0 <= v[0] <= x1 and y0 <= v[1] <= y1
        apart = not has_goal or np.linalg.norm(v[0:2] - v[3:5]) >= MIN_GOAL_DISTANCE
        return bool(inside and apart)

    if params.get("swap"):
        # the object's place traded with its mirror image across the task's own placement region
        # (left for right; front for back where the region has no width). Mirroring across the table's
        # centre line put door-open's door at x < 0, where the expert failed 5 of 10 trials; trading
        # object and goal places failed it on 12 of 30 (reach, push, pick-place, peg-insert).
        lo, hi = (np.asarray(a, dtype=np.float64) for a in region)
        axis = 0 if hi[0] - lo[0] > 1e-6 else 1
        trial = vec.copy()
        trial[axis] = lo[axis] + hi[axis] - vec[axis]
        how = f"object mirrored across its placement region ({'x' if axis == 0 else 'y'} -> {lo[axis] + hi[axis]:.3f} - it)"
        if ok(trial) and not np.array_equal(trial, vec):
            vec[:] = trial
            return {"mode": how, "object": {"from": pt._r(orig), "to": pt._r(vec[0:2])}}
        return {"mode": "kept", "note": "the mirror image is the same place, off the table, or too close to the goal"}
    step = float(params["shift_m"]) * SHIFT_SCALE
    for attempt in range(1, 51):
        theta = float(rng.uniform(0.0, 2 * np.pi))
        trial = vec.copy()
        trial[0:2] = vec[0:2] + step * np.array([np.cos(theta), np.sin(theta)])
        if ok(trial):
            vec[:] = trial
            return {"object": {"offset_m": pt._r(vec[0:2] - orig), "direction_deg": round(float(np.degrees(theta)), 2),
                               "attempts": attempt}, "shift_m": round(step, 4)}
    return {"object": {"offset_m": [0.0, 0.0], "kept": "no direction keeps it on the table"}}
