"""Remote policies: `gdbench serve` in a real subprocess on 127.0.0.1, driven by gdbench's remote
client and by the PyPI package openpi-client; failures of a server are clear errors."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import servers
import websockets
from openpi_client.websocket_client_policy import WebsocketClientPolicy
from policy_module import SOURCE

from gdbench.families import load_suite
from gdbench.families.init_states import load_task_states
from gdbench.fingerprint import served_fingerprint
from gdbench.paths import REPO_DIR
from gdbench.policies.base import Requirements
from gdbench.policies.conventions import ConventionError, get_convention
from gdbench.policies.remote import (
    RemotePolicy,
    RemotePolicyError,
    ServedPolicyChangedError,
    ServerUnavailableError,
)
from gdbench.policies.wire import packb
from gdbench.sim.env import GdbenchEnv

CLI = [sys.executable, "-m", "gdbench.cli"]
KEY = "s3cret-key"


def _env(tmp: Path | None = None, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("GDBENCH_")}
    if tmp is not None:
        (tmp / "mypolicies.py").write_text(SOURCE)
        env["PYTHONPATH"] = str(tmp)
    env.update(extra)
    return env


def gdbench(*args: str, env: dict[str, str] | None = None, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout, env=env or _env(),
                          cwd=REPO_DIR, check=False)


def start_server(*args: str, env: dict[str, str] | None = None) -> tuple[subprocess.Popen[str], int]:
    return servers.start_server(*args, env=env or _env())


def stop(proc: subprocess.Popen[str]) -> str:
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=30)
    return out


def _outcomes(out: Path) -> dict[tuple[str, int], tuple]:
    (run_dir,) = [p for p in (out / "runs").iterdir() if p.is_dir()]
    eps = [json.loads(x) for x in (run_dir / "episodes.jsonl").read_text().splitlines()]
    return {(e["task"], e["trial"]): (e["success"], e["steps"], e["final_state_hash"], e["policy_calls"],
                                      e["error"] and e["error"]["message"]) for e in eps}


def _run_json(out: Path) -> dict:
    (run_dir,) = [p for p in (out / "runs").iterdir() if p.is_dir()]
    return json.loads((run_dir / "run.json").read_text())


@pytest.fixture(scope="module")
def scripted_server() -> Iterator[int]:
    proc, port = start_server("--policy", "scripted", "--port", "0")
    yield port
    assert "stopped after" in stop(proc)


@pytest.fixture(scope="module")
def linear_obs() -> list[dict]:
    """LIBERO-convention observations of real scenes (three trials)."""
    task = load_suite("libero_spatial").task("on_stove")
    env = GdbenchEnv(task, init_states=load_task_states(task), cameras=("agentview", "robot0_eye_in_hand"),
                     image_size=128)
    out = []
    for trial in range(3):
        env.restore_trial({"trial": trial})
        out.append(get_convention("libero").encode(env.observe()))
    env.close()
    return out


# ----------------------------------------------------------------------------- gdbench serve + remote client


def test_healthz_and_metadata(scripted_server: int) -> None:
    with urllib.request.urlopen(f"http://127.0.0.1:{scripted_server}/healthz", timeout=10) as r:
        assert r.status == 200 and r.read().strip() == b"OK"
    meta = WebsocketClientPolicy(host="127.0.0.1", port=scripted_server).get_server_metadata()
    assert meta["gdbench"]["policy"] == "scripted" and meta["gdbench"]["convention"] == "gdbench"
    assert meta["gdbench"]["requirements"]["privileged"] is True


def test_served_scripted_expert_gives_the_in_process_results(scripted_server: int, tmp_path: Path) -> None:
    args = ["--suite", "libero_spatial", "--task", "on_stove", "--task", "table_center", "--trials", "2",
            "--workers", "2"]
    p_remote = gdbench("run", *args, "--policy", "remote", "--policy-arg", f"port={scripted_server}",
                       "--out", str(tmp_path / "remote"))
    p_local = gdbench("run", *args, "--policy", "scripted", "--out", str(tmp_path / "local"))
    assert p_remote.returncode == 0 and p_local.returncode == 0, p_remote.stderr + p_local.stderr
    remote, local = _outcomes(tmp_path / "remote"), _outcomes(tmp_path / "local")
    assert len(remote) == 4 and all(v[0] for v in remote.values())
    assert remote == local
    cfg = _run_json(tmp_path / "remote")["config"]
    assert cfg["policy_adapter"] == "remote" and cfg["observation"]["convention"]["name"] == "gdbench"


def test_remote_client_sends_the_history_stack(tmp_path: Path) -> None:
    """A GaussianDream-style card (agent-view frames at t-10, t-5, t) against a served model."""
    env = _env(tmp_path)
    proc, port = start_server("--policy", "mypolicies:make_linear", "--policy-arg", "history=[10, 5, 0]",
                              "--port", "0", env=env)
    try:
        args = ["--suite", "libero_spatial", "--task", "on_stove", "--trials", "2", "--workers", "1"]
        p_remote = gdbench("run", *args, "--policy", "gaussiandream", "--policy-arg", f"port={port}",
                           "--out", str(tmp_path / "remote"), env=env)
        p_local = gdbench("run", *args, "--policy", "mypolicies:make_linear", "--policy-arg", "history=[10, 5, 0]",
                          "--out", str(tmp_path / "local"), env=env)
    finally:
        stop(proc)
    assert p_remote.returncode == 0 and p_local.returncode == 0, p_remote.stderr + p_local.stderr
    remote, local = _outcomes(tmp_path / "remote"), _outcomes(tmp_path / "local")
    assert all(v[4] is None for v in remote.values()), remote  # the policy checked every image shape
    assert remote == local
    obs_cfg = _run_json(tmp_path / "remote")["config"]["observation"]
    assert obs_cfg["history"] == [10, 5, 0] and obs_cfg["convention"]["name"] == "libero"
    assert obs_cfg["convention"]["orientation"].startswith("rot180")


def test_kitchen_card_sends_robocasas_observation(tmp_path: Path) -> None:
    """The GaussianDream H50 card (robocasa convention, history 10, 5, 0) against a served kitchen model."""
    env = _env(tmp_path)
    proc, port = start_server("--policy", "mypolicies:make_kitchen_linear", "--policy-arg", "history=[10, 5, 0]",
                              "--port", "0", env=env)
    try:
        args = ["--suite", "robocasa_h50", "--task", "TurnOnStove", "--trials", "1", "--workers", "1"]
        p_remote = gdbench("run", *args, "--policy", "gaussiandream-h50", "--policy-arg", f"port={port}",
                           "--out", str(tmp_path / "remote"), env=env)
        p_local = gdbench("run", *args, "--policy", "mypolicies:make_kitchen_linear", "--policy-arg",
                          "history=[10, 5, 0]", "--out", str(tmp_path / "local"), env=env)
    finally:
        stop(proc)
    assert p_remote.returncode == 0 and p_local.returncode == 0, p_remote.stderr + p_local.stderr
    remote, local = _outcomes(tmp_path / "remote"), _outcomes(tmp_path / "local")
    assert all(v[4] is None for v in remote.values()), remote  # the policy checked every image and the state
    assert remote == local
    obs_cfg = _run_json(tmp_path / "remote")["config"]["observation"]
    assert obs_cfg["convention"]["name"] == "robocasa" and obs_cfg["convention"]["orientation"].startswith("flipud")


def test_openpi_client_peer_receives_the_in_process_actions(tmp_path: Path, linear_obs: list[dict]) -> None:
    env = _env(tmp_path, GDBENCH_API_KEY=KEY)
    proc, port = start_server("--policy", "mypolicies:make_linear", "--port", "0", env=env)
    try:
        client = WebsocketClientPolicy(host="127.0.0.1", port=port, api_key=KEY)
        assert client.get_server_metadata()["gdbench"]["convention"] == "libero"
        sys.path.insert(0, str(tmp_path))
        try:
            import mypolicies  # the same module, in this process
        finally:
            sys.path.remove(str(tmp_path))
        local = mypolicies.make_linear()
        for obs in linear_obs:
            reply = client.infer(obs)
            assert reply["actions"].shape == (10, 7)
            np.testing.assert_array_equal(reply["actions"], local.act(obs))
            assert reply["server_timing"]["infer_ms"] >= 0
        with pytest.raises(RuntimeError, match="Error in inference server"):  # a bad request: a text frame
            client.infer({"observation/state": np.zeros(8), "prompt": "x"})
        np.testing.assert_array_equal(client.infer(linear_obs[0])["actions"], local.act(linear_obs[0]))
        with pytest.raises(websockets.InvalidStatus, match="401"):
            WebsocketClientPolicy(host="127.0.0.1", port=port)  # no API key
    finally:
        stop(proc)


def test_killed_server_mid_run_records_errors_then_resume_finishes(tmp_path: Path) -> None:
    proc, port = start_server("--policy", "scripted", "--port", "0")
    out = tmp_path / "out"
    run = subprocess.Popen([*CLI, "run", "--suite", "libero_spatial", "--task", "on_stove", "--trials", "6",
                            "--workers", "1", "--policy", "remote", "--policy-arg", f"port={port}",
                            "--policy-arg", "retries=1", "--policy-arg", "backoff=0.2", "--out", str(out)],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(), cwd=REPO_DIR)
    deadline = time.time() + 300
    lines: list[str] = []
    while time.time() < deadline and len(lines) < 2:
        time.sleep(0.05)
        eps = list((out / "runs").glob("*/episodes.jsonl"))
        lines = eps[0].read_text().splitlines() if eps else []
    proc.kill()  # SIGKILL: no goodbye on the socket
    proc.wait()
    out_text, err = run.communicate(timeout=300)
    assert run.returncode == 3, err  # finished, with episodes that ended in errors: not a success
    assert "ended in errors" in out_text
    first = _outcomes(out)
    assert len(first) == 6
    failed = {k: v for k, v in first.items() if v[4] is not None}
    assert failed and all(not v[0] for v in failed.values())
    assert any("policy server" in v[4] or "connection" in v[4] for v in failed.values()), failed
    assert "--resume" in err and "ended with an error" in err

    proc2, port2 = start_server("--policy", "scripted", "--port", "0")  # the server comes back elsewhere
    try:
        (run_dir,) = [p for p in (out / "runs").iterdir() if p.is_dir()]
        refused = gdbench("run", "--resume", str(run_dir), "--policy-arg", "retries=5")
        assert refused.returncode == 2 and "only where its server lives may change" in refused.stderr
        p = gdbench("run", "--resume", str(run_dir), "--policy-arg", f"port={port2}")
    finally:
        stop(proc2)
    assert p.returncode == 0, p.stderr
    assert f"{len(failed)} that ended with an error run again" in p.stdout
    final = _outcomes(out)
    assert all(v[0] and v[4] is None for v in final.values()), final
    local_out = tmp_path / "local"
    q = gdbench("run", "--suite", "libero_spatial", "--task", "on_stove", "--trials", "6", "--workers", "1",
                "--out", str(local_out))
    assert q.returncode == 0
    assert final == _outcomes(local_out)


def test_a_resume_against_another_served_policy_is_refused(tmp_path: Path) -> None:
    """A run of a served policy, interrupted, resumed against a server that now serves another policy: refused
    (the recorded episodes ran the first one); resumed against the first again: completed, to the numbers of
    an uninterrupted in-process run."""
    a, port_a = start_server("--policy", "scripted", "--port", "0")
    b, port_b = start_server("--policy", "noop", "--port", "0")
    out = tmp_path / "out"
    try:
        run = subprocess.Popen([*CLI, "run", "--suite", "libero_spatial", "--task", "on_stove", "--trials", "4",
                                "--workers", "1", "--policy", "remote", "--policy-arg", f"port={port_a}",
                                "--out", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               env=_env(), cwd=REPO_DIR)
        deadline = time.time() + 300  # a safety net against a hung child, not an assertion
        lines: list[str] = []
        while time.time() < deadline and len(lines) < 1 and run.poll() is None:
            time.sleep(0.05)
            eps = list((out / "runs").glob("*/episodes.jsonl"))
            lines = eps[0].read_text().splitlines() if eps else []
        assert run.poll() is None, "the run ended before it could be interrupted"
        run.kill()
        run.wait()
        (run_dir,) = [p for p in (out / "runs").iterdir() if p.is_dir()]
        meta = json.loads((run_dir / "run.json").read_text())["config"]["policy_server"]
        assert meta["verifiable"] is True and meta["metadata"]["gdbench"]["policy"] == "scripted"
        refused = gdbench("run", "--resume", str(run_dir), "--policy-arg", f"port={port_b}")
        assert refused.returncode != 0 and "Traceback" not in refused.stderr, refused.stderr
        assert "now serves policy noop" in refused.stderr and "policy scripted" in refused.stderr, refused.stderr
        done = gdbench("run", "--resume", str(run_dir), "--policy-arg", f"port={port_a}")
        assert done.returncode == 0, done.stderr
    finally:
        stop(a)
        stop(b)
    local = tmp_path / "local"
    q = gdbench("run", "--suite", "libero_spatial", "--task", "on_stove", "--trials", "4", "--workers", "1",
                "--out", str(local))
    assert q.returncode == 0
    assert {k: v[:4] for k, v in _outcomes(out).items()} == {k: v[:4] for k, v in _outcomes(local).items()}


def test_a_resume_against_a_server_without_identity_is_flagged(tmp_path: Path) -> None:
    from gdbench.api import _check_served_policy

    class Store:
        run_dir = tmp_path

        def release(self) -> None:
            raise AssertionError("an unverifiable server is warned about, not refused")

    silent = {"url": "ws://127.0.0.1:1", "metadata": {"reset_pose": [0]}}
    with pytest.warns(RuntimeWarning, match="gives no identity.*unverifiable"):
        _check_served_policy(Store(), silent, silent)  # type: ignore[arg-type]


def test_server_down_is_a_clear_error(tmp_path: Path) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    p = gdbench("run", "--suite", "libero_spatial", "--trials", "1", "--policy", "pi0", "--policy-arg",
                f"port={port}", "--policy-arg", "retries=1", "--policy-arg", "backoff=0.1", "--out", str(tmp_path))
    assert p.returncode == 2
    assert f"cannot reach policy server ws://127.0.0.1:{port}" in p.stderr and "Traceback" not in p.stderr
    assert "scripts/serve_policy.py" in p.stderr and "gdbench serve" not in p.stderr  # pi0 is served by openpi


def test_card_convention_must_match_the_served_policy(scripted_server: int) -> None:
    with pytest.raises(ConventionError, match="card says 'libero'"):
        RemotePolicy(convention="libero", port=scripted_server)
    with pytest.raises(ValueError, match="must name its observation convention"):
        RemotePolicy(port=scripted_server)


# ----------------------------------------------------------------------------- misbehaving servers


class FakeServer:
    """An openpi-protocol server on 127.0.0.1 that answers each request as ``mode`` says."""

    def __init__(self, mode: str, api_key: str = "", metadata: dict | None = None) -> None:
        from websockets.sync.server import serve

        self.mode = mode
        self.metadata = {"server": "fake"} if metadata is None else metadata  # what a new connection is told
        self.live: list = []

        def auth(conn, request):
            if api_key and request.headers.get("Authorization") != f"Api-Key {api_key}":
                return conn.respond(401, "no\n")
            return None

        self.server = serve(self.handle, "127.0.0.1", 0, compression=None, max_size=None, process_request=auth)
        self.port = self.server.socket.getsockname()[1]
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def handle(self, ws) -> None:
        self.live.append(ws)
        ws.send(packb(self.metadata))
        for _ in ws:
            m = self.mode
            if m == "text":
                ws.send("Traceback (most recent call last):\n  RuntimeError: CUDA out of memory")
            elif m == "garbage":
                ws.send(b"\xc1\xc1\xc1")
            elif m == "no_actions":
                ws.send(packb({"result": 1}))
            elif m == "short":
                ws.send(packb({"actions": np.zeros((3, 7))}))
            elif m == "dim":
                ws.send(packb({"actions": np.zeros((10, 8))}))
            elif m == "nan":
                ws.send(packb({"actions": np.full((10, 7), np.nan)}))
            elif m == "slow":
                time.sleep(1.5)
                ws.send(packb({"actions": np.zeros((10, 7))}))
            elif m == "close":
                ws.close()
                return
            else:
                ws.send(packb({"actions": np.zeros((10, 7), dtype=np.float32)}))

    def close(self) -> None:
        self.server.shutdown()


@pytest.mark.parametrize("mode, message", [
    ("text", "(?s)reported an error:\nTraceback.*CUDA out of memory"),
    ("garbage", "answered garbage"),
    ("no_actions", "replied without 'actions'"),
    ("short", "chunk of 3 action.*shorter than the replan interval 5"),
    ("dim", r"shape \(10, 8\); expected \(chunk, 7\)"),
    ("nan", "NaN"),
    ("slow", "did not answer within 0.5 s"),
    ("close", "connection .* lost"),
])
def test_bad_replies_are_clear_errors(mode: str, message: str, linear_obs: list[dict]) -> None:
    server = FakeServer(mode)
    try:
        policy = RemotePolicy(convention="libero", port=server.port, request_timeout=0.5, retries=0)
        assert policy.requirements == Requirements(cameras=("agentview", "robot0_eye_in_hand"), convention="libero")
        with pytest.raises((RemotePolicyError, ServerUnavailableError), match=message):
            policy.act(linear_obs[0])
        policy.close()
    finally:
        server.close()


def test_a_good_foreign_server_and_api_keys(linear_obs: list[dict], monkeypatch: pytest.MonkeyPatch) -> None:
    server = FakeServer("ok", api_key=KEY)
    try:
        with pytest.raises(ServerUnavailableError, match="HTTP 401.*API key"):
            RemotePolicy(convention="libero", port=server.port)
        monkeypatch.setenv("MY_KEY", KEY)
        policy = RemotePolicy(convention="libero", port=server.port, api_key_env="MY_KEY")
        assert policy.act(linear_obs[0]).shape == (10, 7)
        policy.close()
        with pytest.raises(ValueError, match="NOT_SET.*not set"):
            RemotePolicy(convention="libero", port=server.port, api_key_env="NOT_SET")
    finally:
        server.close()


def test_a_policy_that_changes_behind_its_address_is_refused_not_pooled(linear_obs: list[dict]) -> None:
    """A server restarted with another checkpoint behind the same address: the client's reconnect sees the
    new identity in the metadata and refuses to go on, so no episode of the run mixes two policies."""
    server = FakeServer("ok", metadata={"checkpoint": "ckpt-A", "weights_sha256": "a" * 64})
    try:
        policy = RemotePolicy(convention="libero", port=server.port, retries=0)
        assert policy.fingerprint == {"checkpoint": "ckpt-A", "weights_sha256": "a" * 64}
        assert policy.act(linear_obs[0]).shape == (10, 7)
        for ws in server.live:  # the same server restarted: the connection drops, the metadata says B
            ws.close()
        server.metadata = {"checkpoint": "ckpt-B", "weights_sha256": "b" * 64}
        with pytest.raises(ServedPolicyChangedError, match="now serves another policy.*ckpt-B.*ckpt-A"):
            policy.act(linear_obs[1])
        server.metadata = {"checkpoint": "ckpt-A", "weights_sha256": "a" * 64}  # restored: the run goes on
        assert policy.act(linear_obs[1]).shape == (10, 7)
        policy.close()
    finally:
        server.close()


def test_served_fingerprints() -> None:
    gd = {"gdbench": {"policy": "lerobot", "identity": "act-0123", "weights_sha256": "f" * 64, "version": "0.1"}}
    assert served_fingerprint(gd) == {"policy": "lerobot", "identity": "act-0123", "weights_sha256": "f" * 64}
    assert served_fingerprint({"gdbench": {"policy": "scripted", "identity": "", "weights_sha256": ""}}) == {
        "policy": "scripted"}
    assert served_fingerprint({"checkpoint": "gs://x/pi05_libero/30000", "reset_pose": [0, 1]}) == {
        "checkpoint": "gs://x/pi05_libero/30000"}
    assert served_fingerprint({"reset_pose": [0, 1]}) == {}  # an openpi server that says nothing: unverifiable


def test_not_a_protocol_server() -> None:
    """Something listens but is no websocket server: an error naming the URL, quickly."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen()
    port = srv.getsockname()[1]

    def answer() -> None:
        conn, _ = srv.accept()
        conn.recv(4096)
        conn.sendall(b"HTTP/1.1 404 Not Found\r\nContent-Length: 0\r\n\r\n")
        conn.close()

    threading.Thread(target=answer, daemon=True).start()
    try:
        with pytest.raises(ServerUnavailableError, match=f"127.0.0.1:{port}.*HTTP 404"):
            RemotePolicy(convention="libero", port=port, retries=0)
    finally:
        srv.close()


def test_card_for_another_robot_is_refused_before_connecting(tmp_path: Path) -> None:
    """A LIBERO card on the kitchens (and the kitchen card on a table suite) is a usage error naming the
    missing cameras, not a wait for a server that could never be served."""
    for suite, task, card, missing in (("robocasa_h50", "OpenDrawer", "pi0", "agentview"),
                                       ("libero_spatial", "on_stove", "gaussiandream-h50", "robot0_agentview_left")):
        p = gdbench("run", "--suite", suite, "--task", task, "--policy", card, "--trials", "1",
                    "--out", str(tmp_path), timeout=120)
        assert p.returncode == 2, p.stdout + p.stderr
        assert f"no camera(s) ['{missing}'" in p.stderr and "cannot reach" not in p.stderr
