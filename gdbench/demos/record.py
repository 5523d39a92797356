"""Record scripted-expert demonstrations in the robomimic / LIBERO HDF5 layout (``gdbench demos``).

Demo ``k`` of a task is drawn from the seed of ``(suite, "demo:<task>", attempt)``, a namespace
apart from the frozen evaluation trials (and a demo whose scene hashes like a frozen trial's is
skipped), run by the scripted expert through the ordinary episode runner, and kept only if it
succeeds. One file per task, ``<out>/<suite>/<task>.hdf5``::

    data/                     attrs: suite, suite_version, task, instruction, total (steps), env_args
      demo_0/                 attrs: num_samples, seed, attempt, init_state_hash, instruction, task
        actions               (T, 7) float64   the expert's executed actions
        states                (T, S) float64   MuJoCo's full integration state before each action
        rewards, dones        (T,)             1 at the last (successful) step
        obs/agentview_rgb     (T, H, W, 3) uint8    robosuite's raw orientation (bottom row first,
        obs/eye_in_hand_rgb   (T, H, W, 3) uint8    as LIBERO's datasets store them)
        obs/agentview_depth   (T, H, W, 1) float32  simulator depth in metres
        obs/eye_in_hand_depth (T, H, W, 1) float32
        obs/ee_pos (T, 3), obs/ee_ori (T, 3, axis-angle), obs/gripper_states (T, 2)
        cameras/<camera>/intrinsics  (3, 3)      pinhole matrix of the upright image
        cameras/<camera>/extrinsics  (T, 4, 4)   camera-to-world, OpenCV axes (x right, y down, z ahead)

The file is written demo by demo and flushed, so an interrupted run resumes where it stopped
(``attrs["next_attempt"]``).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from gdbench.seeding import trial_seed

CAMERAS = {"agentview": "agentview", "robot0_eye_in_hand": "eye_in_hand"}  # gdbench camera -> LIBERO key
MUJOCO_TO_OPENCV = np.diag([1.0, -1.0, -1.0])  # MuJoCo cameras look down -z with y up


def demo_seed(suite: str, task: str, attempt: int) -> int:
    """The scene seed of a demo attempt: a namespace apart from the evaluation trials'."""
    return trial_seed(suite, f"demo:{task}", attempt)


def camera_intrinsics(env: Any, camera: str, size: int) -> np.ndarray:
    from gdbench.geometry import intrinsics

    m = env.scene.mj_model
    return intrinsics(float(m.cam_fovy[m.camera(camera).id]), size, size)


def camera_extrinsics(env: Any, camera: str) -> np.ndarray:
    """Camera-to-world pose with OpenCV axes."""
    d, m = env.scene.mj_data, env.scene.mj_model
    i = m.camera(camera).id
    pose = np.eye(4)
    pose[:3, :3] = d.cam_xmat[i].reshape(3, 3) @ MUJOCO_TO_OPENCV
    pose[:3, 3] = d.cam_xpos[i]
    return pose


class DemoRecorder:
    """An episode recorder keeping every step's views, depth, state and camera poses."""

    def __init__(self, size: int = 128) -> None:
        self.size = int(size)
        self.frames: dict[str, list[np.ndarray]] = {}
        self.actions: list[np.ndarray] = []
        self.result: Any = None

    def start(self, env: Any, task: Any, trial: int) -> None:
        self.frames, self.actions, self.result = {}, [], None

    def _frame(self, env: Any) -> None:
        views = env.render_views(tuple(CAMERAS), self.size, depth=True)
        obs = env.observe(cameras=())
        out = {"states": env.scene.get_state(), "ee_pos": obs["state"][:3], "ee_ori": obs["state"][3:6],
               "gripper_states": obs["state"][6:8]}
        for cam, key in CAMERAS.items():
            out[f"{key}_rgb"] = views[f"{cam}_image"]
            out[f"{key}_depth"] = views[f"{cam}_depth"].astype(np.float32)
            out[f"{key}_extrinsics"] = camera_extrinsics(env, cam)
        for k, v in out.items():
            self.frames.setdefault(k, []).append(np.asarray(v))

    def on_query(self, env: Any, step: int, obs: dict[str, Any], actions: np.ndarray) -> None:
        if not self.frames:
            self._frame(env)  # the first observation, after the settle steps

    def on_step(self, env: Any, step: int, action: np.ndarray, info: dict[str, Any]) -> None:
        self.actions.append(np.asarray(action, dtype=np.float64))
        self._frame(env)

    def finish(self, env: Any, result: Any) -> None:
        self.result = result


def _write_demo(group: Any, rec: DemoRecorder, intr: dict[str, np.ndarray], attrs: dict[str, Any]) -> int:
    t = len(rec.actions)
    group.create_dataset("actions", data=np.stack(rec.actions))
    group.create_dataset("states", data=np.stack(rec.frames["states"][:t]))
    rewards = np.zeros(t)
    rewards[-1] = 1.0
    group.create_dataset("rewards", data=rewards)
    group.create_dataset("dones", data=rewards.astype(np.int64))
    obs = group.create_group("obs")
    for key in ("ee_pos", "ee_ori", "gripper_states"):
        obs.create_dataset(key, data=np.stack(rec.frames[key][:t]))
    for cam, key in CAMERAS.items():
        obs.create_dataset(f"{key}_rgb", data=np.stack(rec.frames[f"{key}_rgb"][:t]), compression="gzip",
                           compression_opts=4, chunks=(1, rec.size, rec.size, 3))
        obs.create_dataset(f"{key}_depth", data=np.stack(rec.frames[f"{key}_depth"][:t]), compression="gzip",
                           compression_opts=4, chunks=(1, rec.size, rec.size, 1))
        c = group.create_group(f"cameras/{cam}")
        c.create_dataset("intrinsics", data=intr[cam])
        c.create_dataset("extrinsics", data=np.stack(rec.frames[f"{key}_extrinsics"][:t]))
        c.attrs["image_orientation"] = "raw: bottom row first (flip rows for the upright image the intrinsics use)"
    group.attrs.update({"num_samples": t, **attrs})
    return t


def record_task_demos(task: Any, episodes: int, out_dir: Path, size: int = 128, max_attempts: int | None = None,
                      progress: Callable[[int], None] | None = None) -> Path:
    """Record ``episodes`` successful expert demos of ``task`` (resuming an existing file)."""
    import h5py

    from gdbench.errors import GdbenchError
    from gdbench.families import FAMILIES, family_of, load_task_states
    from gdbench.policies.expert import ScriptedExpert
    from gdbench.protocol.episode import run_episode
    from gdbench.sim.scene import state_hash

    family = family_of(task)
    if not family.scripted_demos:
        served = ", ".join(f.name for f in FAMILIES.values() if f.scripted_demos)
        raise GdbenchError(f"demos are recorded with gdbench's scripted expert, which records them on the "
                           f"{served} suites; {task.suite} is a {family.name} suite")
    path = Path(out_dir) / task.suite / f"{task.name}.hdf5"
    path.parent.mkdir(parents=True, exist_ok=True)
    frozen = {state_hash(s) for s in load_task_states(task)}
    env = family.build_env(task, cameras=(), image_size=size, privileged=True)
    policy = ScriptedExpert()
    rec = DemoRecorder(size)
    intr = {cam: camera_intrinsics(env, cam, size) for cam in CAMERAS}
    limit = max_attempts if max_attempts is not None else 3 * episodes + 10
    try:
        with h5py.File(path, "a") as f:
            data = f.require_group("data")
            data.attrs.update({"suite": task.suite, "suite_version": task.suite_version, "task": task.name,
                               "instruction": task.instruction,
                               "env_args": json.dumps({"env_name": task.env_id, "type": "gdbench", "env_kwargs": {
                                   "cameras": list(CAMERAS), "image_size": size, "control_freq": 20,
                                   "controller": "OSC_POSE"}})})
            done = len([k for k in data if k.startswith("demo_")])
            attempt = int(data.attrs.get("next_attempt", 0))
            while done < episodes:
                if attempt >= limit:
                    raise GdbenchError(f"{task.suite}/{task.name}: only {done} of {episodes} expert demos succeeded "
                                       f"in {attempt} attempts")
                seed = demo_seed(task.suite, task.name, attempt)
                state = env.sample_state(np.random.default_rng(seed))
                attempt += 1
                if state_hash(state) in frozen:
                    continue  # never train on an evaluation scene
                env.init_states = state[None]
                result = run_episode(env, policy, task, 0, "scripted", scene_seed=seed, recorder=rec)
                if result.success and result.error is None:
                    steps = _write_demo(data.create_group(f"demo_{done}"), rec, intr, {
                        "seed": seed, "attempt": attempt - 1, "init_state_hash": result.init_state_hash,
                        "instruction": task.instruction, "task": task.name, "episode": done})
                    data.attrs["total"] = int(data.attrs.get("total", 0)) + steps
                    done += 1
                    if progress is not None:
                        progress(1)
                data.attrs["next_attempt"] = attempt
                f.flush()
    finally:
        env.close()
    return path
