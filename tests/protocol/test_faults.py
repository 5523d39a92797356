"""Fault tests, as a hostile user and a flaky machine would try them (real subprocesses, real
signals, real sockets on 127.0.0.1, bounded in time and count): kill-and-resume cycles at random
moments, interrupts and terminations with two workers, a driver that dies, two writers on one
run, a suite edited between run and resume, and a protocol fuzz of `gdbench serve`."""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import msgpack
import numpy as np
import pytest
from servers import start_server

from gdbench.paths import REPO_DIR, suites_dir
from gdbench.policies.remote import TASK_KEY
from gdbench.policies.wire import packb, unpackb

CLI = [sys.executable, "-m", "gdbench.cli"]
TASK = ["--suite", "libero_spatial", "--task", "on_stove"]
TRIALS = 8


def _env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if not k.startswith("GDBENCH_")}


def gdbench(*args: str, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout, env=_env(), cwd=REPO_DIR,
                          check=False)


def start_run(*args: str) -> subprocess.Popen[str]:
    """`gdbench run ARGS` in its own session (so its whole process group can be inspected and signalled)."""
    # Ctrl-C's disposition as a terminal's foreground process has it: an ignored SIGINT in this test
    # process (something run in it earlier may set SIG_IGN) is inherited through exec, and Python keeps
    # an inherited SIG_IGN, so the run would never see the Ctrl-C the test sends; a handler is not
    # inherited (the child starts with the default)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return subprocess.Popen([*CLI, "run", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                env=_env(), cwd=REPO_DIR, start_new_session=True)
    finally:
        signal.signal(signal.SIGINT, previous)


def episodes(run_dir: Path) -> list[dict]:
    path = run_dir / "episodes.jsonl"
    if not path.is_file():
        return []
    return [json.loads(x) for x in path.read_text().splitlines() if x.endswith("}")]


def wait_for_episodes(run_dir: Path, n: int, timeout: float = 300) -> None:
    deadline = time.time() + timeout
    while time.time() < deadline and len(episodes(run_dir)) < n:
        time.sleep(0.05)
    assert len(episodes(run_dir)) >= n, f"fewer than {n} episodes after {timeout} s"


def group_alive(pgid: int) -> list[str]:
    """The processes still in a process group (empty: nothing left running)."""
    out = subprocess.run(["ps", "-o", "pid=,args=", "-g", str(pgid)], capture_output=True, text=True, check=False)
    return [line for line in out.stdout.splitlines() if line.strip()]


def wait_group_gone(pgid: int, timeout: float = 15) -> list[str]:
    deadline = time.time() + timeout
    while time.time() < deadline and group_alive(pgid):
        time.sleep(0.1)
    return group_alive(pgid)


def outcomes(run_dir: Path) -> dict[tuple[str, int], tuple]:
    return {(e["task"], e["trial"]): (e["success"], e["steps"], e["final_state_hash"], e["error"])
            for e in episodes(run_dir)}


def assert_exactly_once(run_dir: Path, n: int) -> None:
    keys = [(e["task"], e["trial"]) for e in episodes(run_dir)]
    assert len(keys) == len(set(keys)) == n, f"{len(keys)} lines for {len(set(keys))} of {n} episodes"


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, int], tuple]:
    """The uninterrupted run the interrupted ones must equal (8 trials, one worker)."""
    out = tmp_path_factory.mktemp("reference")
    p = gdbench("run", *TASK, "--trials", str(TRIALS), "--workers", "1", "--out", str(out), "--run-id", "ref")
    assert p.returncode == 0, p.stderr
    return outcomes(out / "runs" / "ref")


@pytest.mark.parametrize("how", ["sigint-group", "sigterm-driver"])
def test_interrupt_and_terminate_with_two_workers(tmp_path: Path, how: str,
                                                  reference: dict[tuple[str, int], tuple]) -> None:
    run_dir = tmp_path / "runs" / "r"
    proc = start_run(*TASK, "--trials", str(TRIALS), "--workers", "2", "--out", str(tmp_path), "--run-id", "r")
    wait_for_episodes(run_dir, 2)
    if how == "sigint-group":  # Ctrl-C in a terminal: the whole foreground group gets SIGINT
        os.killpg(proc.pid, signal.SIGINT)
    else:
        proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == (130 if how == "sigint-group" else 143), err
    assert f"gdbench run --resume {run_dir}" in err and "Traceback" not in err
    assert wait_group_gone(proc.pid) == []  # no worker, no resource tracker left behind
    done = len(episodes(run_dir))
    assert 2 <= done < TRIALS
    p = gdbench("run", "--resume", str(run_dir))
    assert p.returncode == 0, p.stderr
    assert_exactly_once(run_dir, TRIALS)
    assert outcomes(run_dir) == reference


def test_sigkill_cycles_lose_and_duplicate_nothing(tmp_path: Path, reference: dict[tuple[str, int], tuple]) -> None:
    """SIGKILL at random moments after some progress (the driver alone: its workers must end by
    themselves; or the whole group), resumed each time (three kills, then the run completes): every
    episode exactly once, as in the uninterrupted run."""
    rng = random.Random(19)
    run_dir = tmp_path / "runs" / "k"
    kills = 0
    proc = start_run(*TASK, "--trials", str(TRIALS), "--workers", "2", "--out", str(tmp_path), "--run-id", "k")
    while True:
        before = len(episodes(run_dir))
        deadline = time.time() + 300
        while proc.poll() is None and len(episodes(run_dir)) == before and time.time() < deadline:
            time.sleep(0.05)  # until this process has finished an episode (or the run is done)
        time.sleep(rng.uniform(0.0, 2.0))  # then a random moment: inside an episode, a write, a start-up
        if proc.poll() is not None or kills == 3:
            _, err = proc.communicate(timeout=300)
            assert proc.returncode == 0, err
            break
        if kills % 2 == 0:
            proc.kill()  # the driver alone: SIGKILL, no cleanup of its own
        else:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        assert wait_group_gone(proc.pid) == [], "workers outlived their killed driver"
        kills += 1
        proc = start_run("--resume", str(run_dir))
    assert kills >= 2, "the run finished before it could be killed twice"
    print(f"{kills} SIGKILLs survived, {TRIALS} episodes each exactly once")
    assert_exactly_once(run_dir, TRIALS)
    assert outcomes(run_dir) == reference


def test_a_second_writer_is_refused_while_the_first_runs(tmp_path: Path) -> None:
    run_dir = tmp_path / "runs" / "w"
    first = start_run(*TASK, "--trials", "6", "--workers", "1", "--out", str(tmp_path), "--run-id", "w")
    wait_for_episodes(run_dir, 1)
    second = gdbench("run", "--resume", str(run_dir))
    assert second.returncode == 2, second.stderr
    assert "is being written by gdbench pid" in second.stderr and "Traceback" not in second.stderr
    _, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    assert_exactly_once(run_dir, 6)
    again = gdbench("run", "--resume", str(run_dir))  # the lock went with its holder
    assert again.returncode == 0 and "6 episodes already done" in again.stdout


def test_a_suite_edited_between_run_and_resume_is_refused(tmp_path: Path) -> None:
    folder = tmp_path / "suites"
    folder.mkdir()
    shutil.copy(suites_dir() / "libero_spatial.toml", folder)
    shutil.copytree(suites_dir() / "init_states", folder / "init_states")
    suite = folder / "libero_spatial.toml"
    run_dir = tmp_path / "runs" / "e"
    p = gdbench("run", "--suite", str(suite), "--task", "on_stove", "--trials", "2", "--workers", "1",
                "--out", str(tmp_path), "--run-id", "e")
    assert p.returncode == 0, p.stderr
    recorded = json.loads((run_dir / "run.json").read_text())["config"]
    assert recorded["sources"]["suite"]["path"] == str(suite.resolve())
    assert (run_dir / "sources" / "suite.toml").read_text() == suite.read_text()
    lines = (run_dir / "episodes.jsonl").read_text().splitlines(keepends=True)
    (run_dir / "episodes.jsonl").write_text(lines[0])  # one episode still to run
    text = suite.read_text()
    suite.write_text(text.replace("max_steps = 220", "max_steps = 5", 1))
    p = gdbench("run", "--resume", str(run_dir))
    assert p.returncode == 2
    assert "suite.max_steps: 220 -> 5" in p.stderr and "Traceback" not in p.stderr
    assert len(episodes(run_dir)) == 1  # nothing ran
    suite.write_text(text)  # restored: the run finishes with what it recorded
    p = gdbench("run", "--resume", str(run_dir))
    assert p.returncode == 0, p.stderr
    assert all(e["steps"] > 5 for e in episodes(run_dir))
    assert recorded["max_steps"]["on_stove"] == 220


# ----------------------------------------------------------------------------- the policy server
def _request() -> dict:
    return {"prompt": "put the bowl on the stove", "state": np.zeros(8)}


def _fuzz_frames(rng: np.random.Generator, n: int) -> list[bytes]:
    """Bounded garbage: random bytes, truncated and wrongly typed msgpack, ndarrays declaring huge
    shapes or object dtypes."""
    good = packb(_request())
    frames = []
    for i in range(n):
        kind = i % 6
        if kind == 0:
            frames.append(rng.bytes(int(rng.integers(1, 2048))))
        elif kind == 1:
            frames.append(good[: int(rng.integers(1, len(good)))])
        elif kind == 2:
            frames.append(msgpack.packb([[1, 2, 3], 7, "text", None, 3.5][int(rng.integers(5))]))
        elif kind == 3:
            frames.append(msgpack.packb({"state": {b"__ndarray__": True, b"data": b"\0" * 8, b"dtype": "<f8",
                                                   b"shape": [int(rng.integers(10**6, 10**12))]}}))
        elif kind == 4:
            frames.append(msgpack.packb({"state": {b"__ndarray__": True, b"data": b"\0" * 8, b"dtype": "|O",
                                                   b"shape": [1]}}))
        else:
            frames.append(msgpack.packb({"prompt": 5, "state": "not an array", TASK_KEY: [1, 2]}))
    return frames


def _peak_rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def test_server_survives_a_protocol_fuzz_and_limits_frames_and_connections(tmp_path: Path) -> None:
    from websockets.exceptions import ConnectionClosed, InvalidStatus
    from websockets.sync.client import connect

    log = open(tmp_path / "serve.log", "w")  # noqa: SIM115 - the server's log, read at the end
    proc, port = start_server("--policy", "random", "--port", "0", "--max-frame-mb", "1", "--max-connections", "8",
                              stderr=log)
    url = f"ws://127.0.0.1:{port}"
    rng = np.random.default_rng(19)
    fuzzed = 0
    try:
        def open_ws():
            ws = connect(url, compression=None, max_size=None, open_timeout=10)
            assert "gdbench" in unpackb(ws.recv(timeout=10))
            return ws

        def answers(ws) -> None:  # a well-formed request still gets actions
            ws.send(packb(_request()))
            reply = ws.recv(timeout=30)
            assert isinstance(reply, bytes), reply
            assert np.asarray(unpackb(reply)["actions"]).shape[1] == 7

        ws = open_ws()
        for batch in range(4):
            for frame in _fuzz_frames(rng, 60):
                ws.send(frame)
                reply = ws.recv(timeout=30)
                fuzzed += 1
                if isinstance(reply, str):  # an error frame: one line, no traceback, no install path
                    assert "\n" not in reply and "Traceback" not in reply, reply
                    assert str(REPO_DIR) not in reply and "site-packages" not in reply, reply
            answers(ws)
        # an oversized frame closes its connection with 1009 and a reason; the server stays up
        with pytest.raises(ConnectionClosed) as closed:
            ws.send(b"\0" * (2 * 2**20))
            ws.recv(timeout=30)
        assert closed.value.rcvd is not None and closed.value.rcvd.code == 1009
        ws = open_ws()
        answers(ws)
        # many connections opened and dropped without a goodbye
        for _ in range(40):
            s = socket.create_connection(("127.0.0.1", port), timeout=5)
            if rng.random() < 0.5:
                s.sendall(b"GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\n")
            s.close()
        answers(ws)
        # the connection limit: 8 at once (this one and 7 more); the 9th is refused with 503
        extra = [open_ws() for _ in range(7)]
        with pytest.raises(InvalidStatus) as refused:
            open_ws()
        assert refused.value.response.status_code == 503
        for w in extra:
            w.close()
        time.sleep(0.5)
        answers(ws)
        fresh = open_ws()  # a slot is free again
        answers(fresh)
        fresh.close()
        ws.close()
        peak = _peak_rss_mb(proc.pid)
        print(f"fuzzed {fuzzed} frames, 40 dropped connections, 1 oversized frame; server peak RSS {peak:.0f} MB")
        assert proc.poll() is None
    finally:
        proc.send_signal(signal.SIGTERM)  # with a connection open: it must close it and stop
        proc.communicate(timeout=30)
        log.close()
    err = (tmp_path / "serve.log").read_text()
    assert proc.returncode == 0, err[-3000:]
    assert "TypeError" in err  # the errors went to the server's own log, the clients got one line each


def test_a_resume_keeps_the_runs_own_no_save_actions(tmp_path: Path) -> None:
    run_dir = tmp_path / "runs" / "n"
    p = gdbench("run", *TASK, "--trials", "2", "--workers", "1", "--no-save-actions", "--out", str(tmp_path),
                "--run-id", "n")
    assert p.returncode == 0, p.stderr
    lines = (run_dir / "episodes.jsonl").read_text().splitlines(keepends=True)
    (run_dir / "episodes.jsonl").write_text(lines[0])
    p = gdbench("run", "--resume", str(run_dir))
    assert p.returncode == 0, p.stderr
    assert_exactly_once(run_dir, 2)
    assert not list(run_dir.rglob("*.npz"))  # the resumed episode kept the run's --no-save-actions
