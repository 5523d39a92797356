"""Episode throughput on the official LIBERO benchmark: gdbench's runner against openpi's LIBERO
client loop, measured side by side in one run (printed, never asserted; the goal is >= 5x).

Both run the same task of ``official_libero_spatial`` in the benchmark's interpreter
(``.venv-libero``), the same ``episodes`` init states, with the same seeded random policy (a chunk
of 10 uniform actions per query, 5 executed; it reads both cameras in the ``libero`` convention):

- gdbench: ``gdbench.evaluate`` with one worker, the policy in-process (declared here); frames are
  rendered only on the steps whose observation the policy reads (one step in five);
- openpi: ``bench/openpi_libero_loop.py``, openpi's ``examples/libero/main.py`` loop as a
  subprocess of the benchmark's interpreter: both cameras rendered and resized on every step.

The two must be the same episodes: every observation the policy was sent (images, state,
prompt) and every final simulator state are compared by hash, and a difference is printed as
such (exit code 1). Episodes/hour counts the episodes' own time (reset to the end); the start-up
of each (interpreter, env construction) is printed beside it.

``--workers N`` adds gdbench with N workers (processes, each with its own benchmark interpreter)
beside: its rate is the run's wall time over its episodes, and its final states are compared.

Usage: python bench/bench_official.py [--episodes 5] [--task NAME] [--rounds 1] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import gdbench.sim  # noqa: F401  (GL backend first)
from gdbench.policies.base import Requirements, TaskInfo

sys.path.insert(0, str(Path(__file__).resolve().parent))
from openpi_libero_loop import episode_rng, observation_digest, random_chunk

SUITE = "official_libero_spatial"
CAMERAS = ("agentview", "robot0_eye_in_hand")
LOOP = Path(__file__).resolve().parent / "openpi_libero_loop.py"
DIGESTS: dict[int, list[str]] = {}  # trial -> the digest of each observation the in-process policy was sent


# ----------------------------------------------------------------------------- the policy
class SeededRandom:
    """Uniform random chunks from a generator seeded by (seed, trial), reading both cameras in the
    ``libero`` convention (it checks their shapes and records a digest of every observation)."""

    requirements = Requirements(cameras=CAMERAS, convention="libero", replan_every=5)

    def __init__(self, chunk: int = 10, action_seed: int = 0) -> None:
        self.chunk, self.action_seed = int(chunk), int(action_seed)
        self.rng = episode_rng(self.action_seed, 0)
        self.digests: list[str] = []

    def reset(self, task: TaskInfo) -> None:
        self.rng = episode_rng(self.action_seed, task.trial)
        self.digests = DIGESTS.setdefault(task.trial, [])
        self.digests.clear()

    def act(self, obs: dict[str, Any]) -> np.ndarray:
        img, wrist, state = obs["observation/image"], obs["observation/wrist_image"], obs["observation/state"]
        if img.shape != (224, 224, 3) or wrist.shape != (224, 224, 3) or img.dtype != np.uint8 or state.shape != (8,):
            raise ValueError(f"not openpi's LIBERO observation: {img.shape} {img.dtype}, {wrist.shape}, {state.shape}")
        self.digests.append(observation_digest(img, wrist, state, obs["prompt"]))
        return random_chunk(self.rng, self.chunk)

    def close(self) -> None:
        pass


def make_policy(chunk: int = 10, action_seed: int = 0) -> SeededRandom:
    """The bench's policy (``bench_official:make_policy``)."""
    return SeededRandom(chunk, action_seed)


# ----------------------------------------------------------------------------- the two loops
@dataclass
class Measured:
    """One side's episodes: their own wall times and steps, start-up, and what identifies them."""

    name: str
    episode_s: list[float]
    steps: list[int]
    startup_s: float
    digests: dict[int, list[str]]
    final_hashes: dict[int, str]

    @property
    def per_hour(self) -> float:
        return 3600.0 * len(self.episode_s) / sum(self.episode_s)

    @property
    def per_step_ms(self) -> float:
        return 1000.0 * sum(self.episode_s) / sum(self.steps)


def run_gdbench(task: str, episodes: int, workers: int = 1) -> Measured:
    """The episodes through ``gdbench.evaluate``: one worker runs the policy in this process (its
    observations are compared with openpi's); more workers run in processes of their own, each with
    its benchmark interpreter, and are timed by the run's wall clock (only final states compared)."""
    import bench_official  # the module evaluate imports the policy from (this file may be __main__)

    from gdbench import evaluate

    bench_official.DIGESTS.clear()
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        run = evaluate(SUITE, "bench_official:make_policy", tasks=[task], trials=episodes, workers=workers, out=out)
        total = time.perf_counter() - t0
    records = sorted(run.latest().values(), key=lambda r: r.trial)
    bad = [r for r in records if r.error is not None]
    if bad:
        raise SystemExit(f"gdbench episode error: {bad[0].error}")
    episode_s = [r.wall_time_s for r in records]
    if workers > 1:  # episodes overlap: the run's wall time per episode, start-up included
        episode_s, startup = [total / len(records)] * len(records), 0.0
    else:
        startup = total - sum(episode_s)
    return Measured(f"gdbench x{workers}" if workers > 1 else "gdbench", episode_s, [r.steps for r in records],
                    startup, {t: list(d) for t, d in bench_official.DIGESTS.items()},
                    {r.trial: r.final_state_hash for r in records})


def run_openpi(task_index: int, episodes: int, max_steps: int) -> Measured:
    """openpi's loop in the benchmark's interpreter (a subprocess)."""
    from gdbench.official.client import NO_CONFIG, libero_python

    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
    env.update(PYTHONNOUSERSITE="1", PYTHONDONTWRITEBYTECODE="1", LIBERO_CONFIG_PATH=str(NO_CONFIG),
               MUJOCO_GL=os.environ.get("MUJOCO_GL", "osmesa"),
               PYOPENGL_PLATFORM=os.environ.get("PYOPENGL_PLATFORM", "osmesa"))
    cmd = [str(libero_python()), str(LOOP), "--suite", "libero_spatial", "--task", str(task_index),
           "--episodes", str(episodes), "--max-steps", str(max_steps), "--replan", "5", "--chunk", "10"]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    total = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"openpi's loop failed:\n{proc.stderr[-3000:]}")
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    eps = out["episodes"]
    episode_s = [e["wall_s"] for e in eps]
    return Measured("openpi", episode_s, [e["steps"] for e in eps], total - sum(episode_s),
                    {e["trial"]: e["digests"] for e in eps}, {e["trial"]: e["final_state_hash"] for e in eps})


# ----------------------------------------------------------------------------- report
def same_episodes(a: Measured, b: Measured, observations: bool = True) -> list[str]:
    """What differs between the two sides' episodes (empty: the same observations and end states;
    ``observations=False``: end states only, for a side whose policy ran in other processes)."""
    problems = []
    for trial in sorted(set(a.final_hashes) | set(b.final_hashes)):
        da, db = a.digests.get(trial, []), b.digests.get(trial, [])
        if observations and da != db:
            first = next((i for i, (x, y) in enumerate(zip(da, db, strict=False)) if x != y), min(len(da), len(db)))
            problems.append(f"trial {trial}: observations differ from query {first} ({len(da)} vs {len(db)} queries)")
        if a.final_hashes.get(trial) != b.final_hashes.get(trial):
            problems.append(f"trial {trial}: final states differ ({a.final_hashes.get(trial)} vs "
                            f"{b.final_hashes.get(trial)})")
    return problems


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--task", default="pick_up_the_black_bowl_on_the_ramekin_and_place_it_on_the_plate")
    ap.add_argument("--rounds", type=int, default=1, help="repeat both sides, alternating which goes first")
    ap.add_argument("--workers", type=int, default=0,
                    help="also run gdbench with this many workers (processes) and print its ratio beside")
    a = ap.parse_args()
    from gdbench.families import load_suite

    task = load_suite(SUITE).task(a.task)
    names = ["openpi", "gdbench"] + ([f"gdbench x{a.workers}"] if a.workers > 1 else [])
    sides: dict[str, list[Measured]] = {name: [] for name in names}
    for rnd in range(a.rounds):
        for name in (names if rnd % 2 == 0 else names[::-1]):
            if name == "openpi":
                m = run_openpi(task.index, a.episodes, task.max_steps)
            else:
                m = run_gdbench(task.name, a.episodes, a.workers if name != "gdbench" else 1)
            sides[name].append(m)
    print(f"{SUITE}/{task.name}: {a.episodes} episode(s) x {a.rounds} round(s), seeded random policy "
          f"(libero convention, both cameras, 5 of each 10-action chunk)")
    print(f"{'loop':12s} {'episodes/hour':>14s} {'per step':>10s} {'per episode':>12s} {'start-up':>9s} {'steps':>6s}")
    rate = {}
    for name, runs in sides.items():
        eps = [s for m in runs for s in m.episode_s]
        steps = [s for m in runs for s in m.steps]
        rate[name] = 3600.0 * len(eps) / sum(eps)
        print(f"{name:12s} {rate[name]:14.1f} {1000 * sum(eps) / sum(steps):8.1f}ms {sum(eps) / len(eps):10.2f}s "
              f"{np.mean([m.startup_s for m in runs]):8.1f}s {int(np.mean(steps)):6d}")
    print(f"ratio: gdbench {rate['gdbench'] / rate['openpi']:.2f}x openpi's episodes/hour, one worker (goal >= 5x)")
    if a.workers > 1:
        name = f"gdbench x{a.workers}"
        print(f"ratio: {name} {rate[name] / rate['openpi']:.2f}x openpi's episodes/hour ({a.workers} workers on "
              f"{os.cpu_count()} cores; its episode time is the run's wall time over its episodes, start-up included)")
    problems = [p for g, o in zip(sides["gdbench"], sides["openpi"], strict=True) for p in same_episodes(g, o)]
    if a.workers > 1:
        problems += [p for g, o in zip(sides[f"gdbench x{a.workers}"], sides["openpi"], strict=True)
                     for p in same_episodes(g, o, observations=False)]
    if problems:
        print("NOT the same episodes:\n  " + "\n  ".join(problems))
        sys.exit(1)
    print("same episodes: every observation sent to the policy and every final simulator state identical")


if __name__ == "__main__":
    main()
