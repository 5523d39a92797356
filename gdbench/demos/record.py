"""Record scripted-expert demonstrations in the robomimic / LIBERO HDF5 layout (``gdbench demos``).

Demo ``k`` of a task is drawn from the seed of ``(suite, "demo:<task>", attempt)``, a namespace
apart from the frozen evaluation trials (and a demo whose scene hashes like a frozen trial's is
skipped), run by the scripted expert through the ordinary episode runner, and kept only if it
succeeds. On gdbench's own suites the scene is the env's procedural placement; on the official
LIBERO suites it is a new init state drawn by the benchmark's own placement (its BDDL regions and
samplers), restored as the benchmark restores the init states it ships. With ``perturb``
(``gdbench demos --perturb object_shift=swap``) each drawn scene is perturbed as evaluation perturbs a
trial, with draws of its own (``demo:<task>:<attempt>``), and ``init_state`` is the perturbed scene:
demos whose layouts a policy cannot memorise. One file per task,
``<out>/<suite>/<task>.hdf5``::

    data/                     attrs: suite, suite_version, task, instruction, family, image_size,
                                     image_orientation, total (steps), env_args, perturbations
      demo_0/                 attrs: num_samples, seed, attempt, init_state_hash, instruction, task
                                     (with perturbations: perturbation_detail)
        init_state            (S0,) float64    the scene the episode started from (before the settle steps;
                                               with perturbations, the perturbed scene)
        actions               (T, 7) float64   the expert's actions (after the settle steps): the executed
                                               ones, or with --noise what the expert meant in each state
        executed_actions      (T, 7) float64   with --noise only: what the env ran (replayed from
                                               init_state after the settle steps, they reproduce the demo)
        states                (T, S) float64   the simulator state before each action (gdbench's
                                               suites: MuJoCo's full integration state; official:
                                               the flattened state its init states are stored in)
        rewards, dones        (T,)             1 at the last (successful) step
        obs/agentview_rgb     (T, H, W, 3) uint8    in the file's image_orientation: "raw" on gdbench's
        obs/eye_in_hand_rgb   (T, H, W, 3) uint8    suites (robosuite's bottom row first, as LIBERO's
        obs/agentview_depth   (T, H, W, 1) float32  datasets store them), "rot180" on the official ones
        obs/eye_in_hand_depth (T, H, W, 1) float32  (as openpi's LIBERO client sends them); depth in metres
        obs/ee_pos (T, 3), obs/ee_ori (T, 3, axis-angle), obs/gripper_states (T, 2)  the policy's state
        cameras/<camera>/intrinsics  (3, 3)      pinhole matrix of the upright image
        cameras/<camera>/extrinsics  (T, 4, 4)   camera-to-world, OpenCV axes (x right, y down, z ahead)

:func:`gdbench.geometry.raw_view` turns either orientation into the raw one. The file is written demo by demo and
flushed, so an interrupted run resumes where it stopped (``attrs["next_attempt"]``).

On the Meta-World suites (``data.attrs["layout"] = "metaworld"``) the demonstrator is the package's own
scripted policy for the task (``metaworld-expert``), the scene is a configuration vector drawn by the package's
task sampling, and a demo stores what LeRobot's Meta-World env would have given a policy, nothing more::

      demo_0/
        init_state            (R,) float64     the package's configuration vector (rand_vec) of the scene
        actions               (T, 4) float64   the executed actions (dx dy dz, gripper)
        rewards, dones        (T,)             1 at the last (successful) step
        obs/state             (T, 39) float64  the package's state observation (its first 4: hand xyz, gripper)
        obs/corner2_lerobot_rgb (T, H, W, 3) uint8   corner2 where LeRobot's env puts it, raw orientation
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from gdbench.seeding import trial_seed

CAMERAS = {"agentview": "agentview", "robot0_eye_in_hand": "eye_in_hand"}  # gdbench camera -> LIBERO key
ORIENTATION_NOTE = {
    "raw": "raw: bottom row first, as LIBERO's datasets store them (flip rows for the upright image the intrinsics use)",
    "rot180": "rot180: rotated 180 degrees, as openpi's LIBERO client sends them (flip columns for the upright "
              "image the intrinsics use)",
}


DEMO_AXES = ("object_shift", "robot_init")  # what a demo's scene may be drawn under (see check_demo_perturbations)


def demo_seed(suite: str, task: str, attempt: int) -> int:
    """The scene seed of a demo attempt: a namespace apart from the evaluation trials'."""
    return trial_seed(suite, f"demo:{task}", attempt)


class DemoRecorder:
    """An episode recorder keeping every step's views, depth, state and camera poses (the env's
    ``demo_frame``: one call per step)."""

    def __init__(self, size: int = 128, labels: Any = None) -> None:
        self.size = int(size)
        self.labels = labels  # a policy whose ``clean_action`` is the label of each step (else the executed action)
        self.frames: dict[str, list[np.ndarray]] = {}
        self.actions: list[np.ndarray] = []  # the labels
        self.executed: list[np.ndarray] = []  # what the env was stepped with
        self.fovy: dict[str, float] = {}
        self.result: Any = None
        self.start_state: np.ndarray | None = None

    def start(self, env: Any, task: Any, trial: int) -> None:
        self.frames, self.actions, self.executed, self.result = {}, [], [], None
        # the restored (and perturbed) scene, before the settle steps: gdbench's own scene, or the
        # simulator state an official env's worker holds
        scene = getattr(env, "scene", None)
        self.start_state = (scene.get_state() if scene is not None and hasattr(scene, "get_state")
                            else np.asarray(env.sim_state(), dtype=np.float64) if hasattr(env, "sim_state") else None)

    def _frame(self, env: Any) -> None:
        f = env.demo_frame(tuple(CAMERAS), self.size)
        state = np.asarray(f["state"], dtype=np.float64)
        out = {"states": f["states"], "ee_pos": state[:3], "ee_ori": state[3:6], "gripper_states": state[6:8]}
        for cam, key in CAMERAS.items():
            out[f"{key}_rgb"] = f[f"{cam}_image"]
            out[f"{key}_depth"] = np.asarray(f[f"{cam}_depth"], dtype=np.float32)
            out[f"{key}_extrinsics"] = f[f"{cam}_pose"]
            self.fovy[cam] = float(f[f"{cam}_fovy"])
        for k, v in out.items():
            self.frames.setdefault(k, []).append(np.asarray(v))

    def on_query(self, env: Any, step: int, obs: dict[str, Any], actions: np.ndarray) -> None:
        if not self.frames:
            self._frame(env)  # the first observation, after the settle steps

    def on_step(self, env: Any, step: int, action: np.ndarray, info: dict[str, Any]) -> None:
        self.executed.append(np.asarray(action, dtype=np.float64))
        label = action if self.labels is None else self.labels.clean_action
        self.actions.append(np.asarray(label, dtype=np.float64))
        self._frame(env)

    def finish(self, env: Any, result: Any) -> None:
        self.result = result


VIEW_CAMERAS = {"metaworld": ("corner2_lerobot",)}  # layout -> the cameras its demos keep


class ViewRecorder:
    """An episode recorder keeping every step's state observation and raw renders of ``cameras`` (at
    ``size``), and the executed actions: the demos of a family whose policies see a LeRobot env's view."""

    def __init__(self, cameras: tuple[str, ...], size: int) -> None:
        self.cameras, self.size = tuple(cameras), int(size)
        self.frames: dict[str, list[np.ndarray]] = {}
        self.actions: list[np.ndarray] = []
        self.result: Any = None
        self.start_state: np.ndarray | None = None

    def start(self, env: Any, task: Any, trial: int) -> None:
        self.frames, self.actions, self.result = {}, [], None

    def _frame(self, env: Any) -> None:
        views = env.render_views(self.cameras, self.size)
        self.frames.setdefault("state", []).append(np.asarray(env.observe(())["state"], dtype=np.float64))
        for cam in self.cameras:
            self.frames.setdefault(f"{cam}_rgb", []).append(np.asarray(views[f"{cam}_image"]))

    def on_query(self, env: Any, step: int, obs: dict[str, Any], actions: np.ndarray) -> None:
        if not self.frames:
            self._frame(env)

    def on_step(self, env: Any, step: int, action: np.ndarray, info: dict[str, Any]) -> None:
        self.actions.append(np.asarray(action, dtype=np.float64))
        self._frame(env)

    def finish(self, env: Any, result: Any) -> None:
        self.result = result


def _write_view_demo(group: Any, rec: ViewRecorder, orientation: str, init_state: np.ndarray,
                     attrs: dict[str, Any]) -> int:
    t = len(rec.actions)
    group.create_dataset("init_state", data=np.asarray(init_state, dtype=np.float64))
    group.create_dataset("actions", data=np.stack(rec.actions))
    rewards = np.zeros(t)
    rewards[-1] = 1.0
    group.create_dataset("rewards", data=rewards)
    group.create_dataset("dones", data=rewards.astype(np.int64))
    obs = group.create_group("obs")
    obs.create_dataset("state", data=np.stack(rec.frames["state"][:t]))
    for cam in rec.cameras:
        obs.create_dataset(f"{cam}_rgb", data=np.stack(rec.frames[f"{cam}_rgb"][:t]), compression="gzip",
                           compression_opts=4, chunks=(1, rec.size, rec.size, 3))
    group.attrs.update({"num_samples": t, **attrs})
    return t


def _write_demo(group: Any, rec: DemoRecorder, orientation: str, init_state: np.ndarray, attrs: dict[str, Any]) -> int:
    from gdbench.geometry import intrinsics

    t = len(rec.actions)
    group.create_dataset("init_state", data=np.asarray(init_state, dtype=np.float64))
    group.create_dataset("actions", data=np.stack(rec.actions))
    if rec.labels is not None:
        group.create_dataset("executed_actions", data=np.stack(rec.executed))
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
        c.create_dataset("intrinsics", data=intrinsics(rec.fovy[cam], rec.size, rec.size))
        c.create_dataset("extrinsics", data=np.stack(rec.frames[f"{key}_extrinsics"][:t]))
        c.attrs["image_orientation"] = ORIENTATION_NOTE[orientation]
    group.attrs.update({"num_samples": t, **attrs})
    return t


def check_demo_perturbations(task: Any, perturb: Any) -> tuple[Any, ...]:
    """The perturbations a demo of ``task`` may be drawn under, canonical: :data:`DEMO_AXES` only, on a
    family that defines them (a clear error otherwise). Distractors change the scene's state size and
    the visual axes its model arrays, so ``init_state`` alone would not rebuild such a demo; the
    observation and language axes act on what a policy receives, which a demo does not store."""
    from gdbench.errors import SettingError
    from gdbench.families import family_of
    from gdbench.suites.perturbations import check_family, perturbation_set

    perts = perturbation_set(perturb or ())
    bad = [p.key for p in perts if p.axis not in DEMO_AXES]
    if bad:
        raise SettingError("perturb", f"demos are drawn under the physical axes {', '.join(DEMO_AXES)} only, not "
                                      f"{', '.join(bad)} (distractors and the visual axes change the scene beyond "
                                      f"its state, the others what a policy receives, which a demo does not store)")
    check_family(perts, family_of(task).name, task.suite)
    return perts


def record_task_demos(task: Any, episodes: int, out_dir: Path, size: int = 128, max_attempts: int | None = None,
                      progress: Callable[[int], None] | None = None, noise: float = 0.0,
                      perturb: Any = ()) -> Path:
    """Record ``episodes`` successful expert demos of ``task`` (resuming an existing file).

    ``noise`` > 0: the expert's arm actions are executed with N(0, noise) added (its ``noise``
    argument), so the demos visit the states a policy's errors lead to, while ``actions`` holds what
    the expert meant in each of them (DART, Laskey et al. 2017: noisy execution, clean labels);
    ``executed_actions`` holds what was executed, and replaying those reproduces the demo.

    ``perturb`` (``["object_shift=swap"]``, :data:`DEMO_AXES` only): each scene perturbed as evaluation
    perturbs a trial, with the demo's own draws; one file holds one set of perturbations."""
    import h5py

    from gdbench.errors import GdbenchError, SettingError
    from gdbench.families import FAMILIES, family_of
    from gdbench.families.init_states import load_task_hashes
    from gdbench.protocol.episode import run_episode
    from gdbench.sim.scene import state_hash
    from gdbench.suites.perturbations import keys

    family = family_of(task)
    if not family.scripted_demos:
        served = ", ".join(f.name for f in FAMILIES.values() if f.scripted_demos)
        raise GdbenchError(f"demos are recorded with gdbench's scripted expert, which records them on the "
                           f"{served} suites; {task.suite} is a {family.name} suite")
    perts = check_demo_perturbations(task, perturb)
    layout = family.demo_layout
    if layout != "libero" and noise > 0:
        raise SettingError("noise", f"demos with execution noise are recorded with gdbench's own expert (LIBERO "
                                    f"layout); {task.suite} is a {family.name} suite, demonstrated by its package's "
                                    f"scripted policies")
    perturbed = keys(perts)
    path = Path(out_dir) / task.suite / f"{task.name}.hdf5"
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.exists():  # a complete file needs no env (building one takes seconds)
        with h5py.File(path, "r") as f:
            data = f.get("data")
            if (data is not None and data.attrs.get("image_size", size) == size
                    and len([k for k in data if k.startswith("demo_")]) >= episodes):
                return path
    frozen = {str(h) for h in load_task_hashes(task)}
    env = family.build_env(task, cameras=(), image_size=size, privileged=True,
                           **({"perturbations": perts} if perts else {}))
    policy, rec, write, env_kwargs = _demonstrator(layout, task, size, noise)
    orientation = env.demo_orientation
    limit = max_attempts if max_attempts is not None else 3 * episodes + 10
    try:
        with h5py.File(path, "a") as f:
            data = f.require_group("data")
            if data.attrs.get("image_size", size) != size:
                raise GdbenchError(f"{path} holds demos at {data.attrs['image_size']} px; record more at that "
                                   f"size (--image-size {data.attrs['image_size']}) or into another folder")
            started = any(k.startswith("demo_") for k in data)  # a file from before --perturb: clean demos
            had = json.loads(str(data.attrs.get("perturbations", "[]" if started else json.dumps(perturbed))))
            for same, flags in ((float(data.attrs.get("action_noise", noise)) == noise,
                                 f"--noise {data.attrs.get('action_noise')}"),
                                (had == perturbed, " ".join(f"--perturb {k}" for k in had) or "no --perturb")):
                if not same:  # one file, one way of recording
                    raise GdbenchError(f"{path} holds demos recorded with {flags}; record more with that or into "
                                       f"another folder")
            data.attrs.update({"suite": task.suite, "suite_version": task.suite_version, "task": task.name,
                               "instruction": task.instruction, "family": family.name, "image_size": size,
                               "image_orientation": orientation,
                               "action_noise": noise, "actions_are": "clean expert labels (executed_actions: "
                               "what ran)" if noise > 0 else "the executed actions",
                               "recorded_by": recorded_by(), "perturbations": json.dumps(perturbed),
                               "layout": layout,
                               "env_args": json.dumps({"env_name": task.env_id, "type": family.name, "env_kwargs": {
                                   "image_size": size, "settle_steps": task.settle_steps, **env_kwargs}})})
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
                if perts:
                    env.draw_perturbations_as(f"demo:{task.name}:{attempt - 1}")
                result = run_episode(env, policy, task, 0, "scripted", scene_seed=seed, recorder=rec,
                                     perturbations=perts)
                extra = {"perturbation_detail": json.dumps(result.perturbation_detail)} if perts else {}
                if result.success and result.error is None:
                    start = rec.start_state if perts and rec.start_state is not None else state
                    steps = write(data.create_group(f"demo_{done}"), rec, orientation, start, {
                        "seed": seed, "attempt": attempt - 1, "init_state_hash": result.init_state_hash,
                        "instruction": task.instruction, "task": task.name, "episode": done, **extra})
                    data.attrs["total"] = int(data.attrs.get("total", 0)) + steps
                    done += 1
                    if progress is not None:
                        progress(1)
                data.attrs["next_attempt"] = attempt
                f.flush()
    finally:
        env.close()
    return path


def _demonstrator(layout: str, task: Any, size: int, noise: float) -> tuple[Any, Any, Callable[..., int], dict[str, Any]]:
    """The demonstrating policy, its recorder, the demo writer and what the file's ``env_args`` say of the env,
    for the family's demo layout."""
    if layout == "libero":
        from gdbench.policies.expert import ScriptedExpert

        policy = ScriptedExpert(noise=noise)
        return (policy, DemoRecorder(size, labels=policy if noise > 0 else None), _write_demo,
                {"cameras": list(CAMERAS), "control_freq": 20, "controller": "OSC_POSE", **demo_env_kwargs(task)})
    from gdbench.policies.metaworld_expert import MetaWorldExpert

    cameras = VIEW_CAMERAS[layout]
    return (MetaWorldExpert(), ViewRecorder(cameras, size), _write_view_demo,
            {"cameras": list(cameras), "control_freq": 80, "env": task.env, "demonstrator": "metaworld-expert"})


def recorded_by() -> str:
    """gdbench's version and, in a git checkout, the commit (``+dirty`` with uncommitted changes) that
    recorded a file: demos of an older renderer differ in pixels (before 2026-12 robosuite's grip-site
    markers were visible in them)."""
    from importlib import metadata

    from gdbench.paths import REPO_DIR, git_revision

    try:
        version = metadata.version("gdbench")
    except metadata.PackageNotFoundError:
        version = "unknown"
    return f"gdbench {version} ({git_revision(REPO_DIR) or 'not a git checkout'})"


def demo_env_kwargs(task: Any) -> dict[str, Any]:
    """What rebuilds a task's env beside its name: the official benchmark's suite, task index, BDDL file
    and env seed for an official task; nothing more for gdbench's own."""
    if getattr(task, "benchmark", None) is None:
        return {}
    return {"benchmark": task.benchmark, "task_index": task.index, "bddl_file": task.bddl, "env_seed": task.env_seed,
            "prompt_source": task.prompt_source}
