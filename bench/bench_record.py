"""Recording overhead per episode (printed, never asserted): the same scripted episodes run plain,
with a video, with a rerun recording, and with both (one render serves both), interleaved.

The hook renders both cameras at 128 x 128 every 2nd control step and at the last step.

Usage: python bench/bench_record.py [--trials 3] [--task on_stove]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import gdbench.sim  # noqa: F401  (GL backend first)
from gdbench.families import load_suite
from gdbench.families.init_states import load_task_states
from gdbench.policies.expert import ScriptedExpert
from gdbench.protocol.episode import run_episode
from gdbench.record.hook import make_hook
from gdbench.sim.env import GdbenchEnv

MODES = {"plain": ("none", "none"), "video": ("all", "none"), "rerun": ("none", "rerun"), "both": ("all", "rerun")}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--suite", default="libero_spatial")
    ap.add_argument("--task", default="on_stove")
    args = ap.parse_args()
    task = load_suite(args.suite).task(args.task)
    env = GdbenchEnv(task, init_states=load_task_states(task), cameras=())
    policy = ScriptedExpert()
    totals = {m: 0.0 for m in MODES}
    steps = 0
    with tempfile.TemporaryDirectory() as tmp:
        make = lambda t, v, r: make_hook(Path(tmp), task.suite, task.name, t, v, 10**6, r)
        run_episode(env, policy, task, 0, "scripted", recorder=make(0, "all", "rerun"))  # warm the renderers
        for trial in range(args.trials):
            order = list(MODES) if trial % 2 == 0 else list(reversed(MODES))
            for mode in order:
                t0 = time.perf_counter()
                r = run_episode(env, policy, task, trial, "scripted", recorder=make(trial, *MODES[mode]))
                totals[mode] += time.perf_counter() - t0
            steps += r.steps
        sizes = {p.suffix: p.stat().st_size for p in Path(tmp).rglob("*.*")}
    env.close()
    base = totals["plain"] / args.trials
    print(f"{args.suite}/{args.task}: {args.trials} episodes, {steps / args.trials:.0f} steps on average")
    for mode, total in totals.items():
        per = total / args.trials
        print(f"  {mode:6s} {per:6.2f} s/episode  {per / base:5.2f}x plain  (+{1000 * (per - base) * args.trials / steps:5.1f}"
              f" ms per step)")
    print("  files of the last episode: " + ", ".join(f"{k} {v / 1e6:.2f} MB" for k, v in sizes.items()))


if __name__ == "__main__":
    main()
