"""One official task's env, run the way openpi's LIBERO client runs it: :class:`LiberoScene`."""

from __future__ import annotations

from typing import Any

import numpy as np

from .benchmark import benchmark
from .layout import shift_objects
from .replay import OpenpiTrials
from .robosuite14 import CameraGates, ModelCache, copy_compiled_models, keep_render_context

# gdbench.geometry's, repeated: the worker imports no gdbench
MUJOCO_TO_OPENCV = np.diag([1.0, -1.0, -1.0])  # MuJoCo cameras look down -z with y up
PROMPT_SOURCES = ("registry", "bddl")


def quat2axisangle(quat: np.ndarray) -> np.ndarray:
    """robosuite's ``transform_utils.quat2axisangle`` (x y z w), on a copy (the official one clips in place)."""
    from robosuite.utils.transform_utils import quat2axisangle as official

    return np.asarray(official(np.array(quat, dtype=np.float64)), dtype=np.float64)


class LiberoScene:
    """One official task's env (``OffScreenRenderEnv``), its trials restored as openpi's loop starts them.

    ``reuse_model=False``: every hard reset compiles its model, as robosuite's own does (for tests).
    """

    def __init__(self, suite: str, index: int, image_size: int = 256, seed: int = 7,
                 prompt_source: str = "registry", cameras: tuple[str, ...] = ("agentview", "robot0_eye_in_hand"),
                 always_render: bool = False, reuse_model: bool = True) -> None:
        from libero.libero.envs import OffScreenRenderEnv

        if prompt_source not in PROMPT_SOURCES:
            raise ValueError(f"prompt_source {prompt_source!r}; valid: {', '.join(PROMPT_SOURCES)}")
        bench = benchmark(suite)
        if not 0 <= index < bench.get_num_tasks():
            raise IndexError(f"{suite} has {bench.get_num_tasks()} tasks; no task {index}")
        self.task = bench.get_task(index)
        self.bddl = bench.get_task_bddl_file_path(index)
        self.init_states = np.asarray(bench.get_task_init_states(index), dtype=np.float64)
        self.image_size = int(image_size)
        self.env = OffScreenRenderEnv(bddl_file_name=self.bddl, camera_names=list(cameras),
                                      camera_heights=self.image_size, camera_widths=self.image_size)
        self.env.seed(seed)  # numpy's global generator, which each reset draws the fixtures' placement from
        inner = self.env.env
        self.models = ModelCache()
        self.trials = OpenpiTrials(inner, self.models)  # the generator now: before trial 0's reset
        self.prompt = self.task.language if prompt_source == "registry" else self.env.language_instruction
        self.gates = CameraGates(tuple(cameras), self.image_size, always_render)
        self.last_obs: dict[str, Any] = {}
        self.trial = -1
        self.scene: Any = None  # the scene's facts, measured once (scene_facts.SceneFacts)
        self.gates.install(inner)
        keep_render_context(inner)
        if reuse_model:
            copy_compiled_models(inner, self.models)

    # -- episode
    def restore(self, trial: int, read: tuple[str, ...] = (), state: np.ndarray | None = None,
                privileged: bool = False, shift: tuple[dict[str, Any], ...] = ()) -> dict[str, Any]:
        """Trial ``trial`` as openpi's loop starts it; with ``state``, that init state instead of the
        benchmark's (a demonstration scene from :meth:`sample_init_state`), restored as trial 0 is.
        With ``read``, the reply holds the restored observation (``obs``: :meth:`observe` of those
        cameras). With ``shift`` (gdbench's ``object_shift`` perturbations, see :mod:`.layout`), the
        init state is restored, its objects moved, and the moved state restored whole in its place;
        the reply's ``shifted_state`` is that state and ``perturbation_detail`` what moved."""
        if state is not None:
            state = np.asarray(state, dtype=np.float64)
            if state.shape != self.init_states.shape[1:]:
                raise ValueError(f"an init state of task {self.task.name} has {self.init_states.shape[1]} values, "
                                 f"not {state.shape}")
            trial = 0
        elif not 0 <= trial < len(self.init_states):
            raise IndexError(f"task {self.task.name} has {len(self.init_states)} init states; no trial {trial}")
        start = self.init_states[trial] if state is None else state
        np.random.set_state(self.trials.generator_before(trial))
        self.trials.samplers_as_openpi(trial + 1)  # the reset adds its own: as at openpi's trial i
        self.env.reset()  # a hard reset rebuilds the model and the (gated) sensors, as openpi's loop does
        self.trials.record(trial + 1, np.random.get_state())
        if not self.gates.by_camera:
            raise RuntimeError("robosuite's reset made no camera sensors to gate (was hard_reset turned off?)")
        self.gates.clock[0] = 0
        self.trial = trial
        out: dict[str, Any] = {"init_state": start.copy()}
        if shift:
            self.gates.arm(())
            self.env.set_init_state(start)
            out["perturbation_detail"] = shift_objects(self.env.env, list(shift))
            start = out["shifted_state"] = self.sim_state()
        self.gates.arm(tuple(read))  # a frame read right after restoring (a suite without settle steps)
        self.last_obs = self.env.set_init_state(start)
        self.gates.arm(())
        out.update(self._status(done=bool(self.env.check_success())))
        return self._with_observation(out, tuple(read), privileged)

    def sample_init_state(self, seed: int) -> np.ndarray:
        """A new init state drawn by the benchmark's own placement (its BDDL regions and samplers,
        as LIBERO drew the init states it ships) from numpy's generator seeded with ``seed``: a
        fresh model build's reset, flattened as the shipped init states are."""
        np.random.seed(int(seed) % 2**32)
        self.trials.samplers_as_openpi(2)  # a fresh env's first reset: the constructor's build and its own
        self.env.reset()
        self.trial = -1  # the episode state is gone: restore before stepping
        return self.sim_state()

    def step(self, action: Any, read: tuple[str, ...] = (), privileged: bool = False) -> dict[str, Any]:
        """One control step with ``action`` as the client validated and clipped it (it is not checked
        again here); with ``read``, the reply holds the observation after it (``obs``)."""
        if self.trial < 0:
            raise RuntimeError("step before restore")
        gates = self.gates
        gates.arm(tuple(read))
        gates.clock[0] += 1
        obs, reward, done, _ = self.env.step(np.asarray(action, dtype=np.float64).tolist())
        for cam in read:
            if not gates.rendered_now(cam):
                raise RuntimeError(f"{cam}: robosuite sampled no frame during step {gates.clock[0]} "
                                   f"(its sampling clock drifted); the frame would not be the official one")
        gates.arm(())
        self.last_obs = obs
        out = {"reward": float(reward), **self._status(done=bool(done))}
        return self._with_observation(out, tuple(read), privileged)

    def _with_observation(self, out: dict[str, Any], read: tuple[str, ...], privileged: bool) -> dict[str, Any]:
        """``out`` with the observation of the ``read`` cameras, when there are any: the client reads
        it after this step, so it comes in this reply (one round trip, the state built once)."""
        out["obs"] = self.observe(read, privileged) if read else None
        return out

    def _status(self, done: bool) -> dict[str, Any]:
        return {"done": done, "subgoals": self.subgoals(), "steps": self.gates.clock[0]}

    def subgoals(self) -> dict[str, bool]:
        """Each goal predicate of the task's BDDL, evaluated by the benchmark's own predicates."""
        inner = self.env.env
        return {"(" + " ".join(str(t) for t in term) + ")": bool(inner._eval_predicate(term))
                for term in inner.parsed_problem["goal_state"]}

    # -- observation
    def observe(self, cameras: tuple[str, ...] = (), privileged: bool = False) -> dict[str, Any]:
        """The last step's observation as openpi's client reads it: the 8-D state and the raw frames."""
        if self.trial < 0:
            raise RuntimeError("observe before a trial was restored (reset(options={'trial': i}) first)")
        obs = self.last_obs
        out: dict[str, Any] = {
            "state": np.concatenate([obs["robot0_eef_pos"], quat2axisangle(obs["robot0_eef_quat"]),
                                     obs["robot0_gripper_qpos"]]).astype(np.float64),
            "instruction": self.prompt,
        }
        for cam in cameras:
            if not self.gates.rendered_now(cam):
                raise RuntimeError(f"{cam}: its frame of step {self.gates.clock[0]} was not rendered (not armed)")
            out[f"{cam}_image"] = np.ascontiguousarray(obs[f"{cam}_image"])
        if privileged:
            out["privileged"] = self.privileged()
        return out

    def facts(self) -> dict[str, Any]:
        """The task's goal and its scene's geometry, as a privileged policy reads them (see scene_facts)."""
        scene = self._scene()
        return {"goal": scene.goal, "objects": scene.objects}

    def _scene(self) -> Any:
        if self.scene is None:
            from .scene_facts import SceneFacts

            self.scene = SceneFacts(self.env.env)
        return self.scene

    def privileged(self) -> dict[str, np.ndarray]:
        """Each object's and fixture's pose (position + w x y z quaternion of its upright frame) and the
        grip site's (``eef``), as gdbench's own envs give them to scripted experts."""
        import mujoco

        sim = self.env.env.sim
        scene = self._scene()
        out = scene.poses(sim)
        site = scene.grip_site
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.asarray(sim.data.site_xmat[site], dtype=np.float64))
        out["eef"] = np.concatenate([sim.data.site_xpos[site], quat]).astype(np.float64)
        return out

    def render_views(self, cameras: tuple[str, ...], image_size: int | None = None) -> dict[str, np.ndarray]:
        """Renders of the current state for recorders (robosuite's raw orientation); physics untouched."""
        size = int(image_size or self.image_size)
        sim = self.env.env.sim
        return {f"{cam}_image": np.ascontiguousarray(sim.render(camera_name=cam, height=size, width=size))
                for cam in cameras}

    def demo_frame(self, cameras: tuple[str, ...], image_size: int) -> dict[str, Any]:
        """What a demonstration stores per step: the flattened simulator state, the 8-D state, and per
        camera its frame and depth (metres) as openpi's client sees them (rotated 180 degrees), its
        pose (camera to world, OpenCV axes: x right, y down, z ahead, of the upright image) and its
        vertical field of view. Renders the current state; physics untouched."""
        sim = self.env.env.sim
        model = sim.model._model
        extent = float(model.stat.extent)
        near, far = float(model.vis.map.znear) * extent, float(model.vis.map.zfar) * extent
        out: dict[str, Any] = {"states": self.sim_state(), "state": self.observe()["state"]}
        for cam in cameras:
            rgb, depth = sim.render(camera_name=cam, height=int(image_size), width=int(image_size), depth=True)
            metres = near / (1.0 - np.asarray(depth, dtype=np.float64) * (1.0 - near / far))
            out[f"{cam}_image"] = np.ascontiguousarray(np.asarray(rgb)[::-1, ::-1])
            out[f"{cam}_depth"] = np.ascontiguousarray(metres[::-1, ::-1, None].astype(np.float32))
            i = sim.model.camera_name2id(cam)
            pose = np.eye(4)
            pose[:3, :3] = np.asarray(sim.data.cam_xmat[i]).reshape(3, 3) @ MUJOCO_TO_OPENCV
            pose[:3, 3] = sim.data.cam_xpos[i]
            out[f"{cam}_pose"] = pose
            out[f"{cam}_fovy"] = float(sim.model.cam_fovy[i])
        return out

    def sim_state(self) -> np.ndarray:
        """The flattened simulator state (time, qpos, qvel), the form of the benchmark's init states."""
        return np.asarray(self.env.get_sim_state(), dtype=np.float64)

    def eef_position(self) -> np.ndarray:
        return np.asarray(self.last_obs["robot0_eef_pos"], dtype=np.float64)

    def model_builds(self) -> dict[str, int]:
        """How many models were compiled from a task's XML and how many hard resets since ``open``
        got a copy of one instead (robosuite14.copy_compiled_models); a replayed reset builds none."""
        return dict(self.models.builds)

    def render_counts(self) -> dict[str, int]:
        return self.gates.render_counts()

    def close(self) -> None:
        env, self.env = self.env, None
        if env is not None:
            env.close()
