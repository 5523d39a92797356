"""A fixed sample of episodes whose hashes must not change when the code is restructured.

Runs the scripted experts on every procedural suite's first task (3 trials), one official suite's first task
(2 trials) and two Meta-World tasks (2 trials each), each with ``gdbench run`` in a fresh results folder, and
writes ``{suite/task/trial: [success, steps, init_state_hash, final_state_hash]}`` as JSON. With ``--against
FILE`` (a sample written by an earlier checkout) it compares and exits 1 on any difference, naming it.

    .venv/bin/python bench/hash_sample.py --out /tmp/after.json --against /tmp/before.json
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "gdbench.cli"]
PROCEDURAL = ("libero_spatial", "libero_object", "libero_goal", "libero_long", "robocasa_h50")


def _first_tasks(suite: str, n: int) -> list[str]:
    out = subprocess.run([*CLI, "list", "tasks", "--suite", suite], check=True, capture_output=True, text=True,
                         cwd=REPO).stdout
    names = [line.split()[0] for line in out.splitlines() if line.strip() and not line.startswith((" ", "#"))]
    if len(names) < n:
        sys.exit(f"hash_sample: `gdbench list tasks --suite {suite}` gave {names!r}; expected {n} task names")
    return names[:n]


def _plan() -> list[tuple[str, list[str], int, str]]:
    """(suite, tasks, trials, policy) of every run in the sample."""
    plan = [(s, _first_tasks(s, 1), 3, "scripted") for s in PROCEDURAL]
    plan.append(("official_libero_spatial", _first_tasks("official_libero_spatial", 1), 2, "scripted"))
    plan.append(("metaworld_mt10", _first_tasks("metaworld_mt10", 2), 2, "metaworld-expert"))
    return plan


def sample(workers: int) -> dict[str, list]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("GDBENCH_")}
    env.setdefault("MUJOCO_GL", "osmesa")
    env.setdefault("PYOPENGL_PLATFORM", "osmesa")
    out: dict[str, list] = {}
    with tempfile.TemporaryDirectory(prefix="gdbench-hash-sample-") as tmp:
        for suite, tasks, trials, policy in _plan():
            root = Path(tmp) / suite
            args = [*CLI, "run", "--suite", suite, "--policy", policy, "--trials", str(trials),
                    "--workers", str(workers), "--out", str(root)]
            for t in tasks:
                args += ["--task", t]
            subprocess.run(args, check=True, env=env, cwd=REPO, stdout=subprocess.DEVNULL)
            for path in (root / "runs").glob("*/episodes.jsonl"):
                for line in path.read_text().splitlines():
                    e = json.loads(line)
                    out[f"{e['suite']}/{e['task']}/{e['trial']}"] = [e["success"], e["steps"], e["init_state_hash"],
                                                                      e["final_state_hash"]]
            print(f"{suite}: {', '.join(tasks)} x {trials}", file=sys.stderr)
    return dict(sorted(out.items()))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="where to write this checkout's sample (JSON)")
    ap.add_argument("--against", type=Path, help="an earlier sample to compare with")
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    got = sample(a.workers)
    a.out.write_text(json.dumps(got, indent=1) + "\n")
    print(f"hash_sample: {len(got)} episodes -> {a.out}")
    if a.against is None:
        return 0
    want = json.loads(a.against.read_text())
    diff = [k for k in sorted(set(want) | set(got)) if want.get(k) != got.get(k)]
    for k in diff:
        print(f"  differs: {k}: before {want.get(k)}, after {got.get(k)}")
    print(f"hash_sample: {len(want)} before, {len(got)} after, {len(diff)} differ")
    return 1 if diff or not got else 0


if __name__ == "__main__":
    sys.exit(main())
