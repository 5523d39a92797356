"""Per-query overhead of the remote path (gdbench serve + remote client on 127.0.0.1) against the
same policy called in-process, measured side by side in one run (printed, never asserted).

Two observation sizes:
1. the scripted expert (gdbench convention: 8-D state + privileged object poses, no images);
2. a LIBERO-convention policy with the GaussianDream request: a 3 x 224 x 224 x 3 agent-view
   stack + a 224 x 224 x 3 wrist image (about 600 kB per request).

Usage: python bench/bench_remote.py [--queries 300]
"""

from __future__ import annotations

import argparse
import os
import select
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import gdbench.sim  # noqa: F401  (GL backend first)
from gdbench.families import load_suite
from gdbench.families.init_states import load_task_states
from gdbench.paths import REPO_DIR
from gdbench.policies.conventions import get_convention
from gdbench.policies.registry import load_card, make_policy
from gdbench.policies.remote import RemotePolicy
from gdbench.protocol.episode import task_info
from gdbench.sim.env import GdbenchEnv

sys.path.insert(0, str(REPO_DIR / "tests"))
from policy_module import SOURCE


def serve(*args: str, env: dict[str, str]) -> tuple[subprocess.Popen[str], int]:
    proc = subprocess.Popen([sys.executable, "-m", "gdbench.cli", "serve", *args, "--port", "0"],
                            stdout=subprocess.PIPE, text=True, env=env, cwd=REPO_DIR)
    assert proc.stdout is not None
    select.select([proc.stdout], [], [], 120)
    line = proc.stdout.readline()
    return proc, int(line.split("ws://127.0.0.1:")[1].split()[0])


def per_query(policy, obs_list: list[dict], reset=None) -> float:
    if reset is not None:
        policy.reset(reset)
    policy.act(obs_list[0])  # warm
    t0 = time.perf_counter()
    for o in obs_list:
        policy.act(o)
    return (time.perf_counter() - t0) / len(obs_list)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--queries", type=int, default=300)
    args = ap.parse_args()
    task = load_suite("libero_spatial").task("on_stove")
    env = GdbenchEnv(task, init_states=load_task_states(task), cameras=("agentview", "robot0_eye_in_hand"),
                     image_size=256)
    env.restore_trial({"trial": 0})
    raw = env.observe()
    env.close()
    info = task_info(task, 1, 0)

    tmp = Path(tempfile.mkdtemp())
    (tmp / "mypolicies.py").write_text(SOURCE)
    sys.path.insert(0, str(tmp))
    penv = {**os.environ, "PYTHONPATH": str(tmp)}

    rows = []
    # 1. scripted expert: small requests
    small = [{k: v for k, v in raw.items() if not k.endswith("_image")}] * args.queries
    local = make_policy(load_card("scripted"))
    proc, port = serve("--policy", "scripted", env=penv)
    try:
        remote = RemotePolicy(convention="gdbench", port=port)
        rows.append(("scripted (state + privileged)", per_query(local, small, info),
                     per_query(remote, small, info), len(remote_payload(small[0]))))
        remote.close()
    finally:
        proc.terminate()
        proc.wait()
    # 2. LIBERO convention with the GaussianDream history stack
    stacked = dict(raw)
    stacked["agentview_image"] = np.stack([raw["agentview_image"]] * 3)
    big = [get_convention("libero").encode(stacked)] * args.queries
    import mypolicies

    local = mypolicies.make_linear(history=[10, 5, 0])
    proc, port = serve("--policy", "mypolicies:make_linear", "--policy-arg", "history=[10, 5, 0]", env=penv)
    try:
        remote = RemotePolicy(convention="libero", port=port)
        rows.append(("libero 3x224 stack + wrist", per_query(local, big, info), per_query(remote, big, info),
                     len(remote_payload(big[0]))))
        remote.close()
    finally:
        proc.terminate()
        proc.wait()
    print(f"{'request':32s} {'in-process':>12s} {'remote':>10s} {'overhead':>10s} {'ratio':>7s} {'bytes':>9s}")
    for name, a, b, size in rows:
        print(f"{name:32s} {1000 * a:10.3f}ms {1000 * b:8.3f}ms {1000 * (b - a):8.3f}ms {b / a:6.1f}x {size:9d}")


def remote_payload(obs: dict) -> bytes:
    from gdbench.policies.wire import packb

    return packb(obs)


if __name__ == "__main__":
    main()
