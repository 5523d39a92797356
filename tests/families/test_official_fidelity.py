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

import subprocess
from pathlib import Path

import numpy as np
from openpi_client import image_tools

from gdbench.families import family_of, open_task
from gdbench.policies.base import Requirements, TaskInfo
from gdbench.protocol.episode import run_episode
from gdbench.sim.libero_worker import state_digest
from gdbench.sim.official_env import libero_python

SUITE = "official_libero_spatial"
TASK = "pick_up_the_black_bowl_next_to_the_ramekin_and_place_it_on_the_plate"
TRIAL = 7
LOOP = Path(__file__).resolve().parents[2] / "bench" / "openpi_libero_loop.py"  # openpi's loop, for its interpreter


class ChunkPolicy:
    """Answers query k with chunk k of a fixed array and keeps every observation it was sent."""

    requirements = Requirements(cameras=("agentview", "robot0_eye_in_hand"), convention="libero", replan_every=5)

    def __init__(self, chunks: np.ndarray) -> None:
        self.chunks, self.seen, self.prompt = chunks, [], ""

    def reset(self, task: TaskInfo) -> None:
        self.prompt = task.instruction

    def act(self, obs: dict) -> np.ndarray:
        self.seen.append(obs)
        return self.chunks[len(self.seen) - 1]

    def close(self) -> None:
        pass


def test_the_policy_sees_what_openpis_client_sends_and_the_episode_ends_the_same(tmp_path: Path) -> None:
    task, hashes = open_task(SUITE, TASK)
    n_queries = -(-task.max_steps // 5)
    rng = np.random.default_rng(11)
    chunks = rng.uniform(-1.0, 1.0, (n_queries, 8, 7))
    chunks[..., :6] *= 0.6
    np.save(tmp_path / "chunks.npy", chunks)
    ref_path = tmp_path / "openpi.npz"
    done = subprocess.run(check=False, args=[
        str(libero_python()), str(LOOP), "--suite", task.benchmark, "--task", str(task.index), "--episodes", "1",
        "--first-trial", str(TRIAL), "--max-steps", str(task.max_steps), "--chunks", str(tmp_path / "chunks.npy"),
        "--save", str(ref_path)],
                          capture_output=True, text=True, timeout=900,
                          env={"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa", "PATH": "/usr/bin:/bin"})
    assert done.returncode == 0, done.stderr[-3000:]
    ref = np.load(ref_path)

    policy = ChunkPolicy(chunks)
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
            expected = image_tools.convert_to_uint8(image_tools.resize_with_pad(frames[k], 224, 224))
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
