"""Episodes of one LeRobot checkpoint through gdbench and through lerobot-eval, timed side by side.

Two pairs, each the same checkpoint on the same env, one run:

- ``libero_object`` (gdbench's procedural scenes): gdbench's ``lerobot`` card against ``lerobot-eval
  --env.type=gdbench`` (gdbench's plugin: the same simulation, stepped by LeRobot's rollout loop);
- Meta-World ``reach``: gdbench's ``lerobot`` card on ``metaworld_mt10`` against ``lerobot-eval
  --env.type=metaworld`` (LeRobot's own Meta-World env).

A random ACT (LeRobot's own code, ``tests/lerobot/make_checkpoint.py``) is made unless
``--libero-checkpoint`` / ``--metaworld-checkpoint`` name trained ones. Both harnesses run one episode
at a time on one torch thread; gdbench's time is its episodes' wall time (``episodes.jsonl``),
lerobot-eval's its rollout time (``eval_s``: policy and env construction excluded from both).

    .venv/bin/python bench/bench_lerobot.py [--episodes 3]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "lerobot"))

import gdbench
from gdbench.policies.lerobot import child_env, lerobot_python


def checkpoint(given: str, out: Path, layout: str, size: int) -> Path:
    if given:
        return Path(given)
    from lerobot_helpers import make_checkpoint

    return make_checkpoint(out / f"act_{layout}", layout, image_size=size)


def through_gdbench(ckpt: Path, suite: str, task: str, n: int, out: Path) -> tuple[float, list[bool]]:
    run = gdbench.evaluate(suite, "lerobot", policy_args={"path": str(ckpt)}, tasks=[task], trials=n, workers=1,
                           out=out)
    return sum(r.wall_time_s for r in run.records), [r.success for r in run.records]


def through_lerobot_eval(ckpt: Path, env_args: list[str], n: int, out: Path) -> tuple[float, float, list[bool]]:
    cmd = [str(lerobot_python().parent / "lerobot-eval"), *env_args, f"--policy.path={ckpt}", "--policy.device=cpu",
           f"--eval.n_episodes={n}", "--eval.batch_size=1", f"--output_dir={out}"]
    env = {**child_env(), "OMP_NUM_THREADS": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "osmesa")}
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    total = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"lerobot-eval failed:\n{done.stderr[-3000:]}")
    info = json.loads((out / "eval_info.json").read_text())
    overall = info.get("overall", info.get("aggregated", {}))
    per = info["per_task"][0]["metrics"]["successes"]
    return float(overall["eval_s"]), total, [bool(s) for s in per]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--libero-checkpoint", default="")
    ap.add_argument("--metaworld-checkpoint", default="")
    ap.add_argument("--skip-metaworld", action="store_true")
    args = ap.parse_args()
    n = args.episodes
    tmp = Path(tempfile.mkdtemp(prefix="bench_lerobot-"))
    rows = []
    ck = checkpoint(args.libero_checkpoint, tmp, "libero", 256)
    g, gs = through_gdbench(ck, "libero_object", "butter", n, tmp / "gd_libero")
    e, etotal, es = through_lerobot_eval(ck, ["--env.type=gdbench", "--env.suite=libero_object", "--env.task=butter",
                                              "--env.image_size=256"], n, tmp / "le_libero")
    rows.append(("libero_object/butter, 256 px (lerobot-eval: gdbench's plugin)", g, e, etotal, gs, es))
    if not args.skip_metaworld:
        ck = checkpoint(args.metaworld_checkpoint, tmp, "metaworld", 480)
        g, gs = through_gdbench(ck, "metaworld_mt10", "reach", n, tmp / "gd_mw")
        e, etotal, es = through_lerobot_eval(ck, ["--env.type=metaworld", "--env.task=reach-v3"], n, tmp / "le_mw")
        rows.append(("Meta-World reach, 480 px (lerobot-eval: LeRobot's own env)", g, e, etotal, gs, es))
    print(f"\n{n} episodes each, one at a time, one torch thread; seconds per episode (rollouts only)")
    print(f"{'pair':62} {'gdbench':>8} {'lerobot-eval':>13} {'ratio':>6}")
    for name, g, e, etotal, gs, es in rows:
        print(f"{name:62} {g / n:8.2f} {e / n:13.2f} {e / g:5.2f}x   (successes {sum(gs)}/{n} and {sum(es)}/{n}; "
              f"lerobot-eval's whole command {etotal:.0f} s)")


if __name__ == "__main__":
    main()
