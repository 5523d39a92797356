"""`gdbench serve --max-batch`: concurrent connections' queries answered by one act_batch call, each
connection its own actions (those of an unbatched policy), inference off the connections' threads,
and the openpi client unchanged (real servers on 127.0.0.1, real sockets)."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import servers
from openpi_client.websocket_client_policy import WebsocketClientPolicy
from websockets.sync.client import connect

from gdbench.paths import REPO_DIR
from gdbench.policies.base import TaskInfo
from gdbench.policies.baselines import RandomPolicy
from gdbench.policies.remote import TASK_KEY
from gdbench.policies.wire import packb, unpackb

SLOW = '''
import time
import numpy as np
from gdbench.policies.base import Requirements

class Slow:
    """act_batch takes 5 s (a big model)."""
    requirements = Requirements(cameras=(), privileged=False, replan_every=5)
    def reset(self, task): pass
    def act(self, obs): return np.zeros((5, 7))
    def batch_state(self, task): return None
    def act_batch(self, obs, tasks, states):
        time.sleep(5.0)
        return [np.zeros((5, 7)) for _ in obs]
    def close(self): pass

def make():
    return Slow()
'''


def start(*args: str, env: dict[str, str] | None = None) -> tuple[subprocess.Popen[str], int]:
    return servers.start_server(*args, env=env or {k: v for k, v in os.environ.items()
                                                   if not k.startswith("GDBENCH_")})


def stop(proc: subprocess.Popen[str]) -> None:
    proc.terminate()
    proc.communicate(timeout=30)


def task(k: int) -> TaskInfo:
    return TaskInfo("libero_spatial", f"t{k}", "put the bowl on the plate", (), seed=1000 + k)


def test_concurrent_connections_share_batches_and_get_their_own_actions() -> None:
    proc, port = start("--policy", "random", "--port", "0", "--max-batch", "8", "--max-wait-ms", "200")
    replies: dict[int, list[dict]] = {}
    barrier = threading.Barrier(8)

    def client(k: int) -> None:
        ws = connect(f"ws://127.0.0.1:{port}", compression=None, max_size=None)
        ws.recv()
        out = []
        for q in range(5):
            obs = {"prompt": "put the bowl on the plate", "state": np.zeros(8)}
            if q == 0:
                obs[TASK_KEY] = task(k).to_wire()
            barrier.wait(timeout=60)  # all eight ask at once
            ws.send(packb(obs))
            out.append(unpackb(ws.recv(timeout=60)))
        ws.close()
        replies[k] = out

    try:
        threads = [threading.Thread(target=client, args=(k,)) for k in range(8)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=120)
        assert sorted(replies) == list(range(8))
        for k, out in replies.items():  # each connection's own episode, as an unbatched policy answers it
            local = RandomPolicy()
            local.reset(task(k))
            for r in out:
                np.testing.assert_array_equal(np.asarray(r["actions"]), local.act({}))
        sizes = [r["server_timing"]["batch_size"] for out in replies.values() for r in out]
        assert max(sizes) > 1, sizes  # queries of different connections shared calls
        # the openpi client, unchanged, still talks to a batching server
        client_policy = WebsocketClientPolicy(host="127.0.0.1", port=port)
        reply = client_policy.infer({"prompt": "x", "state": np.zeros(8)})
        assert np.asarray(reply["actions"]).shape == (5, 7)
    finally:
        stop(proc)


def test_inference_does_not_stall_other_connections(tmp_path: Path) -> None:
    (tmp_path / "slowpolicy.py").write_text(SLOW)
    env = {k: v for k, v in os.environ.items() if not k.startswith("GDBENCH_")}
    env["PYTHONPATH"] = str(tmp_path)
    proc, port = start("--policy", "slowpolicy:make", "--port", "0", "--max-batch", "4", "--max-wait-ms", "1",
                       env=env)
    try:
        busy = connect(f"ws://127.0.0.1:{port}", compression=None, max_size=None)
        busy.recv()
        busy.send(packb({"prompt": "x", "state": np.zeros(8)}))  # the model computes for 5 s
        other = connect(f"ws://127.0.0.1:{port}", compression=None, max_size=None, open_timeout=10)
        assert "gdbench" in unpackb(other.recv(timeout=10))  # a new connection's handshake and metadata
        other.ping().wait(timeout=10)  # pings are answered
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz", timeout=10) as r:
            assert r.status == 200
        with pytest.raises(TimeoutError):  # all that while the model was still computing
            busy.recv(timeout=0)
        assert np.asarray(unpackb(busy.recv(timeout=30))["actions"]).shape == (5, 7)
        busy.close()
        other.close()
    finally:
        stop(proc)


def test_a_policy_without_act_batch_is_refused() -> None:
    p = subprocess.run([sys.executable, "-m", "gdbench.cli", "serve", "--policy", "scripted", "--port", "0",
                        "--max-batch", "4"], capture_output=True, text=True, timeout=120, cwd=REPO_DIR, check=False)
    assert p.returncode == 2 and "has no act_batch" in p.stderr and "Traceback" not in p.stderr
