"""The Ray executor on a real local multi-node Ray cluster (127.0.0.1): the same outcomes as the
process pool, and a node removed mid-run has its episodes re-run elsewhere, none lost or duplicated."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

from ray.cluster_utils import Cluster  # `make setup` installs gdbench[ray]: a missing Ray fails, never skips

from gdbench.paths import REPO_DIR

CLI = [sys.executable, "-m", "gdbench.cli"]
PLAN = ["--suite", "libero_spatial", "--task", "on_stove", "--task", "next_to_plate", "--trials", "4"]


def _env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if not k.startswith("GDBENCH_")}


def episodes(run_dir: Path) -> list[dict]:
    path = run_dir / "episodes.jsonl"
    return [json.loads(x) for x in path.read_text().splitlines() if x.endswith("}")] if path.is_file() else []


def outcomes(run_dir: Path) -> dict[tuple[str, int], tuple]:
    eps = episodes(run_dir)
    keys = [(e["task"], e["trial"]) for e in eps]
    assert len(keys) == len(set(keys)), "an episode recorded twice"
    return {(e["task"], e["trial"]): (e["success"], e["steps"], e["final_state_hash"], e["error"]) for e in eps}


def test_ray_matches_the_pool_and_a_removed_node_loses_nothing(tmp_path: Path) -> None:
    pool = subprocess.run([*CLI, "run", *PLAN, "--workers", "2", "--out", str(tmp_path), "--run-id", "pool"],
                          capture_output=True, text=True, timeout=600, env=_env(), cwd=REPO_DIR, check=False)
    assert pool.returncode == 0, pool.stderr
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0})  # the head runs no actor
    try:
        doomed = cluster.add_node(num_cpus=1)
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        run_dir = tmp_path / "runs" / "ray"
        proc = subprocess.Popen([*CLI, "run", *PLAN, "--workers", "2", "--executor", "ray", "--ray-address",
                                 cluster.address, "--out", str(tmp_path), "--run-id", "ray"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(), cwd=REPO_DIR)
        deadline = time.time() + 600
        while time.time() < deadline and len(episodes(run_dir)) < 2 and proc.poll() is None:
            time.sleep(0.1)
        assert proc.poll() is None, proc.communicate()[1][-3000:]
        cluster.remove_node(doomed)  # a node lost mid-run, with its actor and the episodes it was running
        cluster.add_node(num_cpus=1)  # capacity comes back (a new node) for the replacement actor
        _, err = proc.communicate(timeout=900)
        assert proc.returncode == 0, err[-3000:]
        assert "a Ray actor died" in err  # the lost node's episodes were noticed and run elsewhere
    finally:
        cluster.shutdown()
    assert outcomes(run_dir) == outcomes(tmp_path / "runs" / "pool")  # all 8, once each, as the pool ran them
