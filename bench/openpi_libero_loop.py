"""openpi's LIBERO client loop (``examples/libero/main.py``), with the websocket policy replaced
by a seeded random action chunk, for ``bench/bench_official.py``.

This file is a program for the official benchmark's interpreter (``.venv-libero``): it imports
only the standard library, numpy, PIL and (inside :func:`run`) the benchmark itself; nothing of
gdbench. The loop is openpi's, step for step: ``OffScreenRenderEnv(bddl_file_name, 256, 256)``,
``env.seed(7)``; per episode ``env.reset()``, ``env.set_init_state(init_states[i])``, 10 no-op
steps, then on EVERY step both camera frames rotated 180 degrees and resized with padding to 224
(openpi renders and resizes them whether or not the policy is queried), a query when the action
plan is empty (its first ``replan`` actions executed), until success or ``max_steps + 10`` steps.

:func:`resize_with_pad` and :func:`convert_to_uint8` are a re-implementation of
``openpi_client.image_tools`` (not installed in the benchmark's interpreter), written from its
source: the same PIL calls in the same order.

:func:`random_chunk` is the policy: the bench's in-process policy imports it from here, so both
loops execute the same actions. Output: one JSON object on stdout (per-episode wall times, steps,
success, the digest of every observation the policy was sent, the final simulator state's hash).

With ``--chunks FILE.npy --save OUT.npz`` (one episode, trial ``--first-trial``) the policy's chunks
are read from the file instead (query k gets chunk k), and the loop saves what openpi's client
sends at each query before its resize (both frames rotated 180 degrees, the 8-D state), the
steps, success and the final simulator state: the reference of gdbench's fidelity test
(``tests/families/test_official_fidelity.py``), which resizes with openpi_client itself.

Usage: python openpi_libero_loop.py --suite libero_spatial --task 0 --episodes 3 --max-steps 220
"""

from __future__ import annotations

import argparse
import collections
import hashlib
import json
import math
import os
import sys
import time
from typing import Any

import numpy as np
from PIL import Image

LIBERO_DUMMY_ACTION = [0.0] * 6 + [-1.0]
NUM_STEPS_WAIT = 10
RESIZE_SIZE = 224
ENV_RESOLUTION = 256
ENV_SEED = 7


# ----------------------------------------------------------------------------- the shared policy
def random_chunk(rng: np.random.Generator, chunk: int, action_dim: int = 7) -> np.ndarray:
    """One query's action chunk of the bench's seeded random policy (uniform in [-1, 1])."""
    return rng.uniform(-1.0, 1.0, (chunk, action_dim))


def episode_rng(seed: int, trial: int) -> np.random.Generator:
    """The random policy's generator for one episode (trial ``trial``)."""
    return np.random.default_rng([seed, trial])


def observation_digest(image: np.ndarray, wrist: np.ndarray, state: np.ndarray, prompt: str) -> str:
    """Content hash of one query's observation (images' bytes, the state as float64, the prompt)."""
    h = hashlib.sha256()
    for a in (np.ascontiguousarray(image, dtype=np.uint8), np.ascontiguousarray(wrist, dtype=np.uint8),
              np.ascontiguousarray(state, dtype="<f8")):
        h.update(a.tobytes())
    h.update(prompt.encode())
    return h.hexdigest()[:16]


def state_digest(state: np.ndarray) -> str:
    """gdbench's hash of a simulator state (sha256 of the float64 bytes, 16 hex)."""
    return hashlib.sha256(np.ascontiguousarray(state, dtype="<f8").tobytes()).hexdigest()[:16]


# ----------------------------------------------------------------------------- openpi_client.image_tools
def convert_to_uint8(img: np.ndarray) -> np.ndarray:
    """Re-implementation of ``openpi_client.image_tools.convert_to_uint8``."""
    if np.issubdtype(img.dtype, np.floating):
        img = (255 * img).astype(np.uint8)
    return img


def resize_with_pad(images: np.ndarray, height: int, width: int, method: int = Image.BILINEAR) -> np.ndarray:
    """Re-implementation of ``openpi_client.image_tools.resize_with_pad`` (PIL, zero padding)."""
    if images.shape[-3:-1] == (height, width):
        return images
    original_shape = images.shape
    images = images.reshape(-1, *original_shape[-3:])
    resized = np.stack([_resize_with_pad_pil(Image.fromarray(im), height, width, method) for im in images])
    return resized.reshape(*original_shape[:-3], *resized.shape[-3:])


def _resize_with_pad_pil(image: Image.Image, height: int, width: int, method: int) -> Image.Image:
    cur_width, cur_height = image.size
    if cur_width == width and cur_height == height:
        return image
    ratio = max(cur_width / width, cur_height / height)
    resized_height = int(cur_height / ratio)
    resized_width = int(cur_width / ratio)
    resized_image = image.resize((resized_width, resized_height), resample=method)
    zero_image = Image.new(resized_image.mode, (width, height), 0)
    pad_height = max(0, int((height - resized_height) / 2))
    pad_width = max(0, int((width - resized_width) / 2))
    zero_image.paste(resized_image, (pad_width, pad_height))
    return zero_image


def quat2axisangle(quat: np.ndarray) -> np.ndarray:
    """openpi's ``_quat2axisangle`` (copied from robosuite), as its LIBERO client defines it."""
    quat = np.array(quat, dtype=np.float64)
    if quat[3] > 1.0:
        quat[3] = 1.0
    elif quat[3] < -1.0:
        quat[3] = -1.0
    den = np.sqrt(1.0 - quat[3] * quat[3])
    if math.isclose(den, 0.0):
        return np.zeros(3)
    return (quat[:3] * 2.0 * math.acos(quat[3])) / den


# ----------------------------------------------------------------------------- the loop
class _FileChunks:
    """The policy replaced by a file of chunks: query k gets chunk k."""

    def __init__(self, path: str) -> None:
        self.chunks = list(np.load(path))

    def __call__(self, rng: np.random.Generator, chunk: int) -> np.ndarray:
        return self.chunks.pop(0)


def run(suite_name: str, task_id: int, episodes: int, max_steps: int, replan: int, chunk: int,
        policy_seed: int, first_trial: int = 0, chunks: str | None = None, save: str | None = None
        ) -> dict[str, Any]:
    """openpi's ``eval_libero`` for one task and ``episodes`` episodes; timings and digests."""
    t0 = time.perf_counter()
    from libero.libero import benchmark, get_libero_path
    from libero.libero.envs import OffScreenRenderEnv

    task_suite = benchmark.get_benchmark_dict()[suite_name]()
    task = task_suite.get_task(task_id)
    initial_states = task_suite.get_task_init_states(task_id)
    task_bddl_file = os.path.join(get_libero_path("bddl_files"), task.problem_folder, task.bddl_file)
    env = OffScreenRenderEnv(bddl_file_name=task_bddl_file, camera_heights=ENV_RESOLUTION,
                             camera_widths=ENV_RESOLUTION)
    env.seed(ENV_SEED)
    task_description = task.language
    setup_s = time.perf_counter() - t0
    out: list[dict[str, Any]] = []
    policy = _FileChunks(chunks) if chunks else random_chunk
    sent: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    for trial in range(first_trial, first_trial + episodes):
        out.append(_episode(env, initial_states[trial], task_description, trial, max_steps, replan, chunk,
                            policy_seed, policy, sent))
    if save:
        np.savez(save, images=np.stack([x[0] for x in sent]), wrists=np.stack([x[1] for x in sent]),
                 states=np.stack([x[2] for x in sent]), success=out[-1]["success"], steps=out[-1]["steps"],
                 final_state=np.asarray(env.get_sim_state(), dtype=np.float64))
    env.close()
    return {"setup_s": setup_s, "prompt": task_description, "episodes": out}


def _episode(env: Any, init_state: np.ndarray, prompt: str, trial: int, max_steps: int, replan: int,
             chunk: int, policy_seed: int, policy: Any = random_chunk,
             sent: list[tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None) -> dict[str, Any]:
    """One episode of openpi's loop (its body, with the policy server replaced by :func:`random_chunk`)."""
    t0 = time.perf_counter()
    rng = episode_rng(policy_seed, trial)
    env.reset()
    action_plan: collections.deque = collections.deque()
    obs = env.set_init_state(init_state)
    t = 0
    done = False
    digests: list[str] = []
    steps = 0
    while t < max_steps + NUM_STEPS_WAIT:
        if t < NUM_STEPS_WAIT:
            obs, _reward, done, _info = env.step(LIBERO_DUMMY_ACTION)
            t += 1
            steps += 1
            continue
        img = np.ascontiguousarray(obs["agentview_image"][::-1, ::-1])
        wrist_img = np.ascontiguousarray(obs["robot0_eye_in_hand_image"][::-1, ::-1])
        rotated = (img, wrist_img)
        img = convert_to_uint8(resize_with_pad(img, RESIZE_SIZE, RESIZE_SIZE))
        wrist_img = convert_to_uint8(resize_with_pad(wrist_img, RESIZE_SIZE, RESIZE_SIZE))
        if not action_plan:
            element = {
                "observation/image": img,
                "observation/wrist_image": wrist_img,
                "observation/state": np.concatenate((obs["robot0_eef_pos"], quat2axisangle(obs["robot0_eef_quat"]),
                                                     obs["robot0_gripper_qpos"])),
                "prompt": str(prompt),
            }
            digests.append(observation_digest(element["observation/image"], element["observation/wrist_image"],
                                              element["observation/state"], element["prompt"]))
            if sent is not None:
                sent.append((*rotated, element["observation/state"]))
            action_chunk = policy(rng, chunk)
            assert len(action_chunk) >= replan
            action_plan.extend(action_chunk[:replan])
        action = action_plan.popleft()
        obs, _reward, done, _info = env.step(action.tolist())
        steps += 1
        if done:
            break
        t += 1
    return {"trial": trial, "wall_s": time.perf_counter() - t0, "steps": steps, "success": bool(done),
            "digests": digests, "final_state_hash": state_digest(env.get_sim_state())}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", default="libero_spatial")
    ap.add_argument("--task", type=int, default=0)
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--max-steps", type=int, default=220)
    ap.add_argument("--replan", type=int, default=5)
    ap.add_argument("--chunk", type=int, default=10)
    ap.add_argument("--policy-seed", type=int, default=0)
    # openpi itself always starts at trial 0: a later first trial sees the scene of trial 0's reset count
    ap.add_argument("--first-trial", type=int, default=0)
    ap.add_argument("--chunks", help="a .npy of chunks (query k gets chunk k) instead of the random policy")
    ap.add_argument("--save", help="an .npz of what the client sends at each query (before its resize)")
    a = ap.parse_args()
    report = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)  # whatever the benchmark prints goes to stderr, never into the JSON on stdout
    sys.stdout = sys.stderr
    result = run(a.suite, a.task, a.episodes, a.max_steps, a.replan, a.chunk, a.policy_seed, a.first_trial,
                 a.chunks, a.save)
    report.write(json.dumps(result) + "\n")
    report.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
