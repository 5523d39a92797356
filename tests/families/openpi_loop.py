"""openpi's LIBERO client loop, run in the official benchmark's interpreter: the reference gdbench's
official family is checked against (tests/families/test_official_fidelity.py).

A re-implementation of the loop in openpi's ``examples/libero/main.py`` without its websocket
client: the policy's chunks are read from a file instead of a server. The env is built and stepped
exactly as there: ``OffScreenRenderEnv`` at 256 x 256, ``env.seed(7)``, ``env.reset()`` then
``env.set_init_state(init_states[trial])``, 10 steps of ``[0, 0, 0, 0, 0, 0, -1]``, then at most
``max_steps`` policy steps, a query whenever the action plan is empty (the plan keeps
``replan_steps`` actions of each chunk), success when the env reports ``done``. Both cameras are
rendered on every step, as there. At each query it saves what openpi's client sends before its
resize: the two frames rotated 180 degrees and the 8-D state.

Usage: ``python openpi_loop.py SUITE TASK_INDEX TRIAL MAX_STEPS CHUNKS.npy OUT.npz``.
"""

from __future__ import annotations

import collections
import math
import sys

import numpy as np

REPLAN_STEPS = 5
WAIT_STEPS = 10
DUMMY_ACTION = [0.0] * 6 + [-1.0]


def quat2axisangle(quat: np.ndarray) -> np.ndarray:
    """openpi's ``_quat2axisangle`` (robosuite's formula)."""
    quat = np.array(quat, dtype=np.float64)
    quat[3] = min(max(quat[3], -1.0), 1.0)
    den = np.sqrt(1.0 - quat[3] * quat[3])
    if math.isclose(den, 0.0):
        return np.zeros(3)
    return (quat[:3] * 2.0 * math.acos(quat[3])) / den


def main(suite: str, index: int, trial: int, max_steps: int, chunks_path: str, out_path: str) -> None:
    from libero.libero import benchmark
    from libero.libero.envs import OffScreenRenderEnv

    bench = benchmark.get_benchmark_dict()[suite]()
    init_states = bench.get_task_init_states(index)
    env = OffScreenRenderEnv(bddl_file_name=bench.get_task_bddl_file_path(index), camera_heights=256,
                             camera_widths=256)
    env.seed(7)
    chunks = list(np.load(chunks_path))
    env.reset()
    plan: collections.deque = collections.deque()
    obs = env.set_init_state(init_states[trial])
    images, wrists, states, success, t = [], [], [], False, 0
    while t < max_steps + WAIT_STEPS:
        if t < WAIT_STEPS:
            obs, _, done, _ = env.step(DUMMY_ACTION)
            t += 1
            continue
        img = np.ascontiguousarray(obs["agentview_image"][::-1, ::-1])
        wrist = np.ascontiguousarray(obs["robot0_eye_in_hand_image"][::-1, ::-1])
        if not plan:
            images.append(img)
            wrists.append(wrist)
            states.append(np.concatenate((obs["robot0_eef_pos"], quat2axisangle(obs["robot0_eef_quat"]),
                                          obs["robot0_gripper_qpos"])))
            plan.extend(chunks.pop(0)[:REPLAN_STEPS])
        action = plan.popleft()
        obs, _, done, _ = env.step(action.tolist())
        if done:
            success = True
            break
        t += 1
    # the episode's steps as gdbench counts them: the settle steps and every policy step taken
    steps = t + 1 if success else t
    np.savez(out_path, images=np.stack(images), wrists=np.stack(wrists), states=np.stack(states),
             success=success, steps=steps, final_state=np.asarray(env.get_sim_state(), dtype=np.float64))
    env.close()


if __name__ == "__main__":
    a = sys.argv[1:]
    main(a[0], int(a[1]), int(a[2]), int(a[3]), a[4], a[5])
