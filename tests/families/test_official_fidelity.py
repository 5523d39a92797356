"""Fidelity: gdbench's official LIBERO family against openpi's own LIBERO client loop.

The same episode is run twice from the same init state with the same policy chunks: by openpi's
loop driving the official env directly in the benchmark's interpreter (``bench/openpi_libero_loop.py``: both
cameras rendered on every step, as openpi does), and by gdbench's runner through the official
family (cameras rendered only on the steps a policy reads). The policy must receive the same
inputs at every query, byte for byte (images after openpi_client's own resize, the 8-D state,
the prompt), and the episode must end with the same success, steps and final simulator state.
One whole episode of the shortest suite: every query frame of it is checked against the
always-rendering env.
"""

from __future__ import annotations

import dataclasses
import subprocess
from pathlib import Path

import numpy as np
from openpi_client import image_tools

from gdbench.families import family_of, open_task
from gdbench.official.client import libero_python
from gdbench.official.wire import state_digest
from gdbench.policies.base import Requirements, TaskInfo
from gdbench.protocol.episode import run_episode

SUITE = "official_libero_spatial"
TASK = "pick_up_the_black_bowl_next_to_the_ramekin_and_place_it_on_the_plate"
# a task whose BDDL sets a joint state (the drawer the bowl stands in): LIBERO adds that sampler to a
# list at every model build, so each reset draws more than the one before it (see the worker's
# _property_samplers_as_openpi)
DRAWER_TASK = "pick_up_the_black_bowl_in_the_top_drawer_of_the_wooden_cabinet_and_place_it_on_the_plate"
TRIAL = 0  # openpi's loop runs a task's trials in order; its trial 0 is the first reset (the others: below)
LOOP = Path(__file__).resolve().parents[2] / "bench" / "openpi_libero_loop.py"  # openpi's loop, for its interpreter


class ChunkPolicy:
    """Answers trial i's query k with ``chunks[i][k]`` and keeps every observation it was sent."""

    requirements = Requirements(cameras=("agentview", "robot0_eye_in_hand"), convention="libero", replan_every=5)

    def __init__(self, chunks: dict[int, np.ndarray]) -> None:
        self.chunks, self.seen, self.prompt, self.trial, self.k = chunks, [], "", -1, 0

    def reset(self, task: TaskInfo) -> None:
        self.prompt, self.trial, self.k = task.instruction, task.trial, 0

    def act(self, obs: dict) -> np.ndarray:
        self.seen.append(obs)
        self.k += 1
        return self.chunks[self.trial][self.k - 1]

    def close(self) -> None:
        pass


def openpi_loop(tmp: Path, benchmark: str, index: int, first_trial: int, episodes: int, max_steps: int,
                chunks: np.ndarray) -> dict[str, np.ndarray]:
    """openpi's loop over ``episodes`` trials from ``first_trial``, in order, in one env (its
    interpreter); query k of the run gets ``chunks[k]``. Returns what it saved."""
    np.save(tmp / "chunks.npy", chunks)
    done = subprocess.run(check=False, args=[
        str(libero_python()), str(LOOP), "--suite", benchmark, "--task", str(index), "--episodes", str(episodes),
        "--first-trial", str(first_trial), "--max-steps", str(max_steps), "--chunks", str(tmp / "chunks.npy"),
        "--save", str(tmp / "openpi.npz")],
        capture_output=True, text=True, timeout=900,
        env={"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa", "PATH": "/usr/bin:/bin"})
    assert done.returncode == 0, done.stderr[-3000:]
    return dict(np.load(tmp / "openpi.npz"))


def openpi_frame(frame: np.ndarray) -> np.ndarray:
    """What openpi's client sends of a rotated frame: openpi_client's own resize with padding."""
    return image_tools.convert_to_uint8(image_tools.resize_with_pad(frame, 224, 224))


def test_the_policy_sees_what_openpis_client_sends_and_the_episode_ends_the_same(tmp_path: Path) -> None:
    task, hashes = open_task(SUITE, TASK)
    n_queries = -(-task.max_steps // 5)
    rng = np.random.default_rng(11)
    chunks = rng.uniform(-1.0, 1.0, (n_queries, 8, 7))
    chunks[..., :6] *= 0.6
    ref = openpi_loop(tmp_path, task.benchmark, task.index, TRIAL, 1, task.max_steps, chunks)

    policy = ChunkPolicy({TRIAL: chunks})
    env = family_of(task).build_env(task, init_states=hashes, cameras=policy.requirements.cameras,
                                    image_size=256)
    try:
        result = run_episode(env, policy, task, TRIAL, "chunks")
        final_state = env.sim_state()
        renders = env.render_counts()
    finally:
        env.close()

    assert result.error is None, result.error
    assert policy.prompt == task.language == result.instruction  # the base suite sends the registry's language
    assert len(policy.seen) == len(ref["images"]) == n_queries
    for k, obs in enumerate(policy.seen):
        for key, frames in (("observation/image", ref["images"]), ("observation/wrist_image", ref["wrists"])):
            expected = openpi_frame(frames[k])
            got = obs[key]
            assert got.dtype == expected.dtype and got.shape == expected.shape == (224, 224, 3), key
            assert np.array_equal(got, expected), f"query {k}: {key} differs from openpi's client"
        assert obs["observation/state"].dtype == ref["states"].dtype
        assert np.array_equal(obs["observation/state"], ref["states"][k]), f"query {k}: state differs"
        assert obs["prompt"] == task.language
    assert result.success == bool(ref["success"])
    assert result.steps == int(ref["steps"]) == task.settle_steps + task.max_steps
    assert np.array_equal(final_state, ref["final_state"])
    assert result.final_state_hash == state_digest(ref["final_state"])
    # rendered only for the queries: once per query and camera (openpi's loop renders every step)
    assert renders == {"agentview": n_queries, "robot0_eye_in_hand": n_queries}


def test_trial_i_is_openpis_trial_i_in_any_order(tmp_path: Path) -> None:
    """openpi runs a task's trials in order in one env, and each reset draws the fixtures' placement
    (which the init states do not hold) from numpy's generator: trial i's scene is the one after i
    resets. gdbench gives trial i that scene whatever it ran before (here trials 2, 0, 1 against
    openpi's 0, 1, 2): the same first frames and state, the same end."""
    task, hashes = open_task(SUITE, DRAWER_TASK)
    short = dataclasses.replace(task, max_steps=5)  # one query per episode
    chunks = np.random.default_rng(5).uniform(-0.5, 0.5, (3, 5, 7))
    ref = openpi_loop(tmp_path, task.benchmark, task.index, 0, 3, short.max_steps, chunks)
    policy = ChunkPolicy({i: chunks[i][None] for i in range(3)})
    env = family_of(short).build_env(short, init_states=hashes, cameras=policy.requirements.cameras)
    finals = {}
    try:
        for trial in (2, 0, 1):
            result = run_episode(env, policy, short, trial, "chunks")
            assert result.error is None, result.error
            finals[trial] = env.sim_state()
            obs = policy.seen[-1]
            assert np.array_equal(obs["observation/image"], openpi_frame(ref["images"][trial])), trial
            assert np.array_equal(obs["observation/wrist_image"], openpi_frame(ref["wrists"][trial])), trial
            assert np.array_equal(obs["observation/state"], ref["states"][trial]), trial
    finally:
        env.close()
    assert np.array_equal(finals[2], ref["final_state"])  # openpi's last episode is trial 2
