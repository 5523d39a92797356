"""Throughput of big evaluations, measured side by side in one run on this machine (printed, never
asserted). Goals: 1 -> 2 processes >= 1.8x; Ray's time on the pool's plan <= 1.1x the pool's.

1. Observations (policy queries) and control steps per second per simulator process, the policy
   remote (`gdbench serve` on 127.0.0.1, `bench/throughput_policies.py`, reading the cameras its
   convention names): a LIBERO-style suite, a kitchen suite and the official LIBERO.
2. Scaling: the same plan (scripted expert, in-process) on 1 and on 2 worker processes.
3. Ray: the same plan on 2 Ray actors (a local cluster started before the clock) against 2 pool
   workers.
4. The batching server: 8 concurrent clients querying a small torch model whose cost per call is
   mostly fixed, served with --max-batch 8 against one query per call.
5. Demand and supply: how many simulator processes one server keeps busy, for a given policy
   latency per batch, from the official LIBERO's query rate measured in 1.

Usage: python bench/bench_throughput.py [--episodes 2] [--queries 60] [--scale-trials 12]
"""

from __future__ import annotations

import argparse
import json
import os
import select
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

import gdbench.sim  # noqa: F401  (GL backend first)
from gdbench.api import prepare_run
from gdbench.paths import REPO_DIR

BENCH = Path(__file__).resolve().parent
SUITES = [("LIBERO-style", "libero_spatial", "on_stove", "libero"),
          ("kitchen", "robocasa_h50", "PnPCounterToCab", "robocasa"),
          ("official LIBERO", "official_libero_spatial",
           "pick_up_the_black_bowl_between_the_plate_and_the_ramekin_and_place_it_on_the_plate", "libero")]


def serve(*args: str) -> tuple[subprocess.Popen[str], int]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(BENCH), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.Popen([sys.executable, "-m", "gdbench.cli", "serve", *args, "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env, cwd=REPO_DIR)
    assert proc.stdout is not None
    select.select([proc.stdout], [], [], 180)
    line = proc.stdout.readline()
    return proc, int(line.split("ws://127.0.0.1:")[1].split()[0])


def timed_run(out: Path, suite: str, tasks: list[str], trials: int, workers: int, policy: str = "scripted",
              args: dict | None = None, executor: str = "pool") -> tuple[float, list[dict]]:
    prepared = prepare_run(suite, policy, tasks=tasks, trials=trials, workers=workers, out=out,
                           policy_args=args, executor=executor, save_actions=False)
    t0 = time.perf_counter()
    prepared.execute()
    wall = time.perf_counter() - t0
    eps = [json.loads(x) for x in prepared.store.episodes_path.read_text().splitlines()]
    assert all(e["error"] is None for e in eps), [e["error"] for e in eps if e["error"]]
    return wall, eps


def per_process_rates(out: Path, episodes: int) -> dict[str, tuple[float, float]]:
    rates = {}
    for label, suite, task, conv in SUITES:
        proc, port = serve("--policy", f"throughput_policies:{conv}")
        try:
            _, eps = timed_run(out, suite, [task], episodes, 1, "remote", {"port": port, "convention": conv})
        finally:
            proc.terminate()
            proc.wait()
        t = sum(e["wall_time_s"] for e in eps)
        rates[label] = (sum(e["policy_calls"] for e in eps) / t, sum(e["steps"] for e in eps) / t)
    return rates


def batching_ratio(queries: int, clients: int = 8) -> tuple[float, float]:
    from websockets.sync.client import connect

    from gdbench.policies.wire import packb, unpackb

    def load(port: int) -> float:
        barrier = threading.Barrier(clients)

        def client() -> None:
            ws = connect(f"ws://127.0.0.1:{port}", compression=None, max_size=None)
            ws.recv()
            barrier.wait()
            for _ in range(queries):
                ws.send(packb({"prompt": "x", "state": np.zeros(8)}))
                unpackb(ws.recv(timeout=120))
            ws.close()

        threads = [threading.Thread(target=client) for _ in range(clients)]
        t0 = time.perf_counter()
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        return clients * queries / (time.perf_counter() - t0)

    out = []
    for batch in ("1", "8"):
        proc, port = serve("--policy", "throughput_policies:mlp", "--max-batch", batch, "--max-wait-ms", "5")
        try:
            out.append(load(port))
        finally:
            proc.terminate()
            proc.wait()
    return out[0], out[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=2, help="episodes per suite for the per-process rates")
    ap.add_argument("--queries", type=int, default=60, help="queries per client for the batching server")
    ap.add_argument("--scale-trials", type=int, default=12, help="trials per task of the scaling and Ray plans")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        rates = per_process_rates(out, a.episodes)
        print("1. per simulator process, policy remote (gdbench serve on 127.0.0.1)")
        print(f"   {'suite':<18} {'observations/s':>15} {'steps/s':>9}")
        for label, (q, s) in rates.items():
            print(f"   {label:<18} {q:>15.1f} {s:>9.1f}")

        plan = ("libero_spatial", ["on_stove", "next_to_plate"], a.scale_trials)
        one, _ = timed_run(out, *plan, workers=1)
        two, _ = timed_run(out, *plan, workers=2)
        print(f"2. scaling ({len(plan[1]) * plan[2]} scripted episodes of {plan[0]}): 1 process {one:.1f} s, "
              f"2 processes {two:.1f} s: {one / two:.2f}x (goal >= 1.8x)")

        import ray

        ray.init(include_dashboard=False, log_to_driver=False, configure_logging=False,
                 runtime_env={"env_vars": {k: os.environ[k] for k in ("MUJOCO_GL", "PYOPENGL_PLATFORM")
                                           if k in os.environ}})
        try:
            on_ray, _ = timed_run(out, *plan, workers=2, executor="ray")
        finally:
            ray.shutdown()
        print(f"3. Ray: 2 actors {on_ray:.1f} s against 2 pool workers {two:.1f} s: {on_ray / two:.2f}x "
              f"(goal <= 1.1x; the cluster started before the clock)")

        single, batched = batching_ratio(a.queries)
        print(f"4. batching server, 8 concurrent clients, a small torch model: one query per call {single:.0f} "
              f"queries/s, --max-batch 8 {batched:.0f} queries/s: {batched / single:.2f}x")

        q = rates["official LIBERO"][0]
        print(f"5. demand and supply (official LIBERO: {q:.1f} queries/s per simulator process when the policy "
              f"answers at once):")
        print(f"   {'latency per batch':>18} {'batch 1':>9} {'batch 8':>9}   simulator processes one server keeps busy")
        for lat in (0.02, 0.05, 0.1, 0.2):
            print(f"   {lat * 1000:>15.0f} ms {1 / (lat * q):>9.1f} {8 / (lat * q):>9.1f}")


if __name__ == "__main__":
    main()
