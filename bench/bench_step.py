"""Speed ratios measured side by side in one run (printed, never asserted).

1. gdbench env.step (physics + goal predicates + state, no cameras) vs robosuite's own
   env.step on the same scene: target <= 1.10x.
2. Reset to a frozen trial vs a robosuite hard reset (model rebuilt): target <= 1/50.

Both for a LIBERO-style table task (Panda) and a kitchen task (PandaOmron; its five kitchens are
built before the resets are timed, as a run builds them once).

Usage: python bench/bench_step.py [--steps 400] [--resets 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import gdbench.sim  # noqa: F401  (GL backend first)
from gdbench.families.gym import make_env


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=800)
    ap.add_argument("--resets", type=int, default=5)
    args = ap.parse_args()
    for suite, task in (("libero_spatial", "table_center"), ("robocasa_h50", "PnPCounterToSink")):
        print(f"{suite}/{task}:")
        measure(suite, task, args.steps, args.resets)


def measure(suite: str, task: str, steps: int, resets: int) -> None:
    env = make_env(suite, task, cameras=())
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.3, 0.3, (steps, env.action_space.shape[0]))
    robosuite_actions = actions
    if env.action_space.shape[0] == 12:  # the kitchen's layout -> robosuite's (arm 6, torso, base 3, gripper)
        actions[:, 4] = -1.0
        robosuite_actions = np.concatenate([actions[:, 5:11], actions[:, 3:4], np.zeros((steps, 3)),
                                            actions[:, 11:12]], axis=1)
        for i in range(50):
            env.reset(options={"trial": i})  # build the five kitchens
    env.reset(options={"trial": 0})
    scene = env.scene  # trials 0..7 (the timed blocks) are all in this scene
    block = max(1, steps // 8)
    t_h = t_b = 0.0
    for rep in range(8):  # interleaved blocks, alternating which goes first, to cancel drift
        for which in ((0, 1) if rep % 2 == 0 else (1, 0)):
            env.reset(options={"trial": rep})
            t0 = time.perf_counter()
            if which == 0:
                for a in actions[:block]:
                    env.step(a)  # gdbench: physics, goal predicates, observation (no cameras)
                t_h += time.perf_counter() - t0
            else:
                for a in robosuite_actions[:block]:
                    scene.step(a)  # robosuite's own MujocoEnv.step on the same scene
                t_b += time.perf_counter() - t0
    n = 8 * block
    print(f"  step: gdbench {1000 * t_h / n:.2f} ms, robosuite {1000 * t_b / n:.2f} ms, ratio {t_h / t_b:.3f}x "
          "(target <= 1.10x)")
    t0 = time.perf_counter()
    for i in range(50):
        env.reset(options={"trial": i})
    soft = (time.perf_counter() - t0) / 50
    scene.hard_reset = True
    t0 = time.perf_counter()
    for _ in range(resets):
        scene.reset()
    hard = (time.perf_counter() - t0) / resets
    scene.hard_reset = False
    print(f"  reset: frozen trial {1000 * soft:.1f} ms, robosuite hard reset {1000 * hard:.0f} ms, "
          f"ratio 1/{hard / soft:.0f} (target <= 1/50)")
    env.close()


if __name__ == "__main__":
    main()
