"""Baselines (no-op, replay) and batched policy queries, through the real command line."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from policy_module import SOURCE

from gdbench.paths import REPO_DIR

CLI = [sys.executable, "-m", "gdbench.cli"]
TASK = ["--suite", "libero_spatial", "--task", "on_stove"]


def gdbench(tmp: Path, *args: str) -> subprocess.CompletedProcess[str]:
    (tmp / "mypolicies.py").write_text(SOURCE)
    env = {k: v for k, v in os.environ.items() if not k.startswith("GDBENCH_")}
    env["PYTHONPATH"] = str(tmp)
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=600, env=env, cwd=REPO_DIR,
                          check=False)


def _run_dir(out: Path) -> Path:
    (run_dir,) = [p for p in (out / "runs").iterdir() if p.is_dir()]
    return run_dir


def _outcomes(out: Path) -> dict[tuple[str, int], tuple]:
    eps = [json.loads(x) for x in (_run_dir(out) / "episodes.jsonl").read_text().splitlines()]
    return {(e["task"], e["trial"]): (e["success"], e["steps"], e["final_state_hash"], e["policy_calls"],
                                      e["error"]) for e in eps}


def test_replay_reproduces_the_recorded_episodes_exactly(tmp_path: Path) -> None:
    p = gdbench(tmp_path, "run", *TASK, "--trials", "2", "--workers", "1", "--out", str(tmp_path / "a"))
    assert p.returncode == 0, p.stderr
    recorded = _outcomes(tmp_path / "a")
    assert all(v[0] for v in recorded.values())
    actions = sorted((_run_dir(tmp_path / "a") / "actions").rglob("*.npz"))
    assert [a.name for a in actions] == ["000.npz", "001.npz"]
    q = gdbench(tmp_path, "run", *TASK, "--trials", "2", "--workers", "2", "--policy", "replay",
                "--policy-arg", f'run="{_run_dir(tmp_path / "a")}"', "--out", str(tmp_path / "b"))
    assert q.returncode == 0, q.stderr
    replayed = _outcomes(tmp_path / "b")
    for key, (success, steps, final, _, error) in recorded.items():
        assert replayed[key][:3] == (success, steps, final) and replayed[key][4] is None


def test_replay_of_a_run_without_actions_is_refused(tmp_path: Path) -> None:
    p = gdbench(tmp_path, "run", *TASK, "--trials", "1", "--policy", "noop", "--no-save-actions",
                "--out", str(tmp_path / "a"))
    assert p.returncode == 0, p.stderr
    (ep,) = _outcomes(tmp_path / "a").values()
    assert ep[0] is False and ep[1] == 10 + 220  # settle steps + the whole budget, arm still
    q = gdbench(tmp_path, "run", *TASK, "--trials", "1", "--policy", "replay", "--policy-arg",
                f'run="{_run_dir(tmp_path / "a")}"', "--out", str(tmp_path / "b"))
    assert q.returncode == 2 and "no recorded actions" in q.stderr and "Traceback" not in q.stderr
    r = gdbench(tmp_path, "run", *TASK, "--trials", "1", "--policy", "replay", "--out", str(tmp_path / "c"))
    assert r.returncode == 2 and "replay needs params.run" in r.stderr


def test_batched_queries_do_not_change_outcomes(tmp_path: Path) -> None:
    """A learned-policy stand-in answering 3 episodes per call gives the unbatched results."""
    base = [*TASK, "--trials", "3", "--policy", "mypolicies:make_linear"]
    p = gdbench(tmp_path, "run", *base, "--workers", "1", "--out", str(tmp_path / "single"))
    q = gdbench(tmp_path, "run", *base, "--workers", "1", "--batch", "3", "--out", str(tmp_path / "batched"))
    assert p.returncode == 0 and q.returncode == 0, p.stderr + q.stderr
    assert "batches of 3" in q.stdout
    single, batched = _outcomes(tmp_path / "single"), _outcomes(tmp_path / "batched")
    assert len(single) == 3 and all(v[4] is None for v in single.values())
    assert batched == single
    cfg = json.loads((_run_dir(tmp_path / "batched") / "run.json").read_text())["config"]
    assert cfg["batch"] == 3


def test_batched_random_policy_and_worker_count(tmp_path: Path) -> None:
    base = [*TASK, "--trials", "3", "--policy", "random"]
    p = gdbench(tmp_path, "run", *base, "--workers", "1", "--out", str(tmp_path / "single"))
    q = gdbench(tmp_path, "run", *base, "--workers", "2", "--batch", "2", "--out", str(tmp_path / "batched"))
    assert p.returncode == 0 and q.returncode == 0, p.stderr + q.stderr
    assert _outcomes(tmp_path / "batched") == _outcomes(tmp_path / "single")


def test_batch_needs_a_batching_policy(tmp_path: Path) -> None:
    p = gdbench(tmp_path, "run", *TASK, "--trials", "2", "--batch", "2", "--out", str(tmp_path))
    assert p.returncode == 2 and "has no act_batch" in p.stderr and "Traceback" not in p.stderr
