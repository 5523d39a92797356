"""Speed ratios measured side by side in one run (printed, never asserted).

1. gdbench env.step (physics + goal predicates + 8-D state, no cameras) vs robosuite's own
   env.step on the same scene: target <= 1.10x.
2. Reset to a frozen trial vs a robosuite hard reset (model rebuilt): target <= 1/50.

Usage: python bench/bench_step.py [--steps 400] [--resets 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import gdbench.sim  # noqa: F401  (GL backend first)
from gdbench.suites.registry import make_env


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=800)
    ap.add_argument("--resets", type=int, default=5)
    args = ap.parse_args()
    env = make_env("libero_spatial", "table_center", cameras=())
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.3, 0.3, (args.steps, 7))
    scene = env.scene
    block = max(1, args.steps // 8)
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
                for a in actions[:block]:
                    scene.step(a)  # robosuite's own MujocoEnv.step on the same scene
                t_b += time.perf_counter() - t0
    n = 8 * block
    print(f"step: gdbench {1000 * t_h / n:.2f} ms, robosuite {1000 * t_b / n:.2f} ms, ratio {t_h / t_b:.3f}x "
          "(target <= 1.10x)")
    t0 = time.perf_counter()
    for i in range(50):
        env.reset(options={"trial": i})
    soft = (time.perf_counter() - t0) / 50
    scene.hard_reset = True
    t0 = time.perf_counter()
    for _ in range(args.resets):
        scene.reset()
    hard = (time.perf_counter() - t0) / args.resets
    scene.hard_reset = False
    print(f"reset: frozen trial {1000 * soft:.1f} ms, robosuite hard reset {1000 * hard:.0f} ms, "
          f"ratio 1/{hard / soft:.0f} (target <= 1/50)")
    env.close()


if __name__ == "__main__":
    main()
