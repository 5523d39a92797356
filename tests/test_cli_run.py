"""The `gdbench` command line, run as real subprocesses on real scenes and real result folders."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from gdbench.families import load_suite
from gdbench.paths import REPO_DIR

SUITE = "libero_spatial"
CLI = [sys.executable, "-m", "gdbench.cli"]


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("GDBENCH_")}
    env["PYTHONWARNINGS"] = "default"
    return env


def gdbench(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout, env=_env(), check=False,
                          cwd=REPO_DIR)


def _run_dirs(out: Path) -> list[Path]:
    return sorted(p for p in (out / "runs").iterdir() if p.is_dir()) if (out / "runs").is_dir() else []


def _episodes(run_dir: Path) -> list[dict]:
    return [json.loads(line) for line in (run_dir / "episodes.jsonl").read_text().splitlines() if line.strip()]


def _outcomes(run_dir: Path) -> dict[tuple[str, int], tuple[bool, int, str]]:
    eps = _episodes(run_dir)
    out = {(e["task"], e["trial"]): (e["success"], e["steps"], e["final_state_hash"]) for e in eps}
    assert len(out) == len(eps), "an episode was recorded twice"
    return out


# ----------------------------------------------------------------------------- scripted runs


def _scripted_run(tmp_path_factory: pytest.TempPathFactory, workers: int) -> Path:
    out = tmp_path_factory.mktemp(f"scripted_w{workers}")
    p = gdbench("run", "--suite", SUITE, "--task", "table_center", "--task", "on_stove", "--trials", "2",
                "--workers", str(workers), "--out", str(out))
    assert p.returncode == 0, p.stdout + p.stderr
    assert "Traceback" not in p.stderr
    (run_dir,) = _run_dirs(out)
    assert f"{workers} worker{'s' if workers > 1 else ''}" in p.stdout and "2 tasks x 2 trials" in p.stdout
    assert "(4/4)" in p.stdout  # the summary table
    return run_dir


@pytest.fixture(scope="module")
def run_w1(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _scripted_run(tmp_path_factory, 1)


@pytest.fixture(scope="module")
def run_w2(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _scripted_run(tmp_path_factory, 2)


def test_scripted_run_records_every_episode(run_w1: Path) -> None:
    meta = json.loads((run_w1 / "run.json").read_text())
    cfg = meta["config"]
    assert cfg["suite"] == SUITE and cfg["tasks"] == ["table_center", "on_stove"] and cfg["trials"] == 2
    assert cfg["policy"] == "scripted" and cfg["workers"] == 1
    outcomes = _outcomes(run_w1)
    assert set(outcomes) == {(t, i) for t in ("table_center", "on_stove") for i in (0, 1)}
    assert all(success for success, _, _ in outcomes.values()), outcomes
    suite = load_suite(SUITE)
    for e in _episodes(run_w1):
        assert e["error"] is None
        assert e["suite"] == SUITE and e["policy"] == "scripted"
        budget = suite.settle_steps + suite.task(e["task"]).max_steps
        assert suite.settle_steps < e["steps"] < budget
        assert len(e["final_state_hash"]) == 16


def test_workers_do_not_change_outcomes(run_w1: Path, run_w2: Path) -> None:
    a, b = _outcomes(run_w1), _outcomes(run_w2)
    assert a == b
    assert sum(s for s, _, _ in b.values()) == 4
    assert json.loads((run_w2 / "run.json").read_text())["config"]["workers"] == 2
    # distinct episodes end in distinct states: equal hashes above are not a coincidence
    assert len({h for _, _, h in a.values()}) == 4


def test_report_tables(run_w1: Path, tmp_path: Path) -> None:
    out = tmp_path / "tables"
    p = gdbench("report", "tables", "--runs", str(run_w1), "--out", str(out))
    assert p.returncode == 0, p.stdout + p.stderr
    for name in ("per_task.csv", "per_task.md", "per_suite.csv", "per_suite.md"):
        assert (out / name).is_file(), name
        assert f"wrote {out / name}" in p.stdout
    with open(out / "per_task.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {r["task"] for r in rows} == {"table_center", "on_stove"}
    for r in rows:
        assert (r["policy"], r["suite"], r["successes"], r["trials"], r["errors"]) == \
            ("scripted", SUITE, "2", "2", "0")
        assert float(r["rate"]) == 100.0
        assert float(r["ci_low"]) < 100.0  # two trials: a wide interval
    md = (out / "per_suite.md").read_text()
    assert SUITE in md and "scripted" in md
    assert "100.0% (4/4)" in md


# ----------------------------------------------------------------------------- random policy


def test_random_policy_fails(tmp_path: Path) -> None:
    p = gdbench("run", "--suite", SUITE, "--task", "table_center", "--trials", "2", "--policy", "random",
                "--workers", "1", "--out", str(tmp_path))
    assert p.returncode == 0, p.stdout + p.stderr
    (run_dir,) = _run_dirs(tmp_path)
    eps = _episodes(run_dir)
    assert sorted(e["trial"] for e in eps) == [0, 1]
    assert all(e["policy"] == "random" and e["error"] is None for e in eps)
    assert sum(e["success"] for e in eps) == 0
    budget = load_suite(SUITE).settle_steps + load_suite(SUITE).task("table_center").max_steps
    assert all(e["steps"] == budget for e in eps)  # ran to the step budget
    assert "(0/2)" in p.stdout


# ----------------------------------------------------------------------------- kill and resume


def _lines(path: Path) -> int:
    try:
        return path.read_bytes().count(b"\n")
    except FileNotFoundError:
        return 0


def test_kill_and_resume(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = subprocess.Popen([*CLI, "run", "--suite", SUITE, "--task", "table_center", "--trials", "6",
                             "--workers", "1", "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=_env(), cwd=REPO_DIR)
    try:
        deadline = time.monotonic() + 240  # a safety net against a hung child, not an assertion
        episodes = None
        while time.monotonic() < deadline and proc.poll() is None:
            dirs = _run_dirs(out)
            if dirs:
                episodes = dirs[0] / "episodes.jsonl"
                if _lines(episodes) >= 2:
                    break
            time.sleep(0.05)
        assert proc.poll() is None, "the run ended before it could be killed: " + proc.stderr.read().decode()
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    (run_dir,) = _run_dirs(out)
    assert episodes == run_dir / "episodes.jsonl"
    before = episodes.read_bytes()
    complete = before[: before.rfind(b"\n") + 1]
    n_before = complete.count(b"\n")
    assert 2 <= n_before < 6
    with open(episodes, "ab") as f:  # a torn write: half a record, no newline
        f.write(b'{"suite":"libero_spatial","suite_version":"1","task":"table_cen')

    p = gdbench("run", "--resume", str(run_dir), "--out", str(out))
    assert p.returncode == 0, p.stdout + p.stderr
    assert "Traceback" not in p.stderr
    assert f"({n_before} episodes already done)" in p.stdout
    assert len(_run_dirs(out)) == 1  # resumed in place, no new run
    after = episodes.read_bytes()
    assert after.startswith(complete)  # finished episodes are kept byte for byte
    eps = _episodes(run_dir)  # every line parses: the torn tail is gone
    keys = Counter((e["task"], e["trial"]) for e in eps)
    assert keys == Counter({("table_center", i): 1 for i in range(6)})
    assert all(e["success"] and e["error"] is None for e in eps)
    corrupt = list(run_dir.glob("episodes.jsonl.corrupt-*"))
    assert len(corrupt) == 1
    assert corrupt[0].read_bytes().endswith(b'"task":"table_cen')

    # resuming a finished run runs nothing and changes nothing
    again = gdbench("run", "--resume", run_dir.name, "--out", str(out))
    assert again.returncode == 0, again.stdout + again.stderr
    assert "(6 episodes already done)" in again.stdout
    assert episodes.read_bytes() == after


# ----------------------------------------------------------------------------- bad input


@pytest.fixture()
def a_file(tmp_path: Path) -> Path:
    f = tmp_path / "regular_file"
    f.write_text("not a folder\n")
    return f


BAD = {
    "unknown_suite": (["run", "--suite", "libero_spatil"], ["did you mean 'libero_spatial'"]),
    "unknown_task": (["run", "--suite", SUITE, "--task", "table_centre"],
                     ["unknown task", "'table_centre'", "did you mean 'table_center'"]),
    "unknown_policy": (["run", "--suite", SUITE, "--policy", "scriptd"],
                       ["unknown policy 'scriptd'", "did you mean 'scripted'"]),
    "zero_trials": (["run", "--suite", SUITE, "--trials", "0"], ["--trials", "positive"]),
    "too_many_trials": (["run", "--suite", SUITE, "--trials", "51"], ["--trials", "50"]),
    "negative_workers": (["run", "--suite", SUITE, "--workers", "-1"], ["--workers", "positive"]),
    "no_suite": (["run"], ["--suite"]),
    "list_unknown_suite": (["list", "tasks", "--suite", "nope"], ["unknown suite 'nope'", SUITE]),
    "unknown_policy_arg": (["run", "--suite", SUITE, "--policy-arg", "nosie=0.1"], ["nosie", "noise"]),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_exits_2(case: str, tmp_path: Path) -> None:
    args, fragments = BAD[case]
    if args[0] == "run":
        args = [*args, "--out", str(tmp_path / "out")]
    p = gdbench(*args)
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    assert "Traceback" not in p.stderr
    for frag in fragments:
        assert frag in p.stderr, p.stderr
    assert not (tmp_path / "out").exists()  # nothing was created for a rejected run


def test_unwritable_out_exits_2(a_file: Path) -> None:
    out = a_file / "results"
    p = gdbench("run", "--suite", SUITE, "--task", "table_center", "--trials", "1", "--out", str(out))
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    assert "Traceback" not in p.stderr
    assert "gdbench: error:" in p.stderr
    assert str(out) in p.stderr
    assert a_file.read_text() == "not a folder\n"


# ----------------------------------------------------------------------------- list and doctor


def test_list_suites() -> None:
    p = gdbench("list", "suites")
    assert p.returncode == 0, p.stderr
    lines = {line.split()[0]: line for line in p.stdout.splitlines() if line.strip()}
    assert SUITE in lines
    assert "10 tasks" in lines[SUITE] and "220" in lines[SUITE]
    if (REPO_DIR / "suites" / "libero_object.toml").is_file():
        assert "libero_object" in lines and "280" in lines["libero_object"]


def test_list_tasks() -> None:
    p = gdbench("list", "tasks", "--suite", SUITE)
    assert p.returncode == 0, p.stderr
    suite = load_suite(SUITE)
    lines = [line for line in p.stdout.splitlines() if line.strip()]
    assert len(lines) == 10
    for t, line in zip(suite.tasks, lines, strict=True):
        assert line.split()[0] == t.name
        assert line.endswith(t.instruction)
        assert "pick up the black bowl" in line and "place it on the plate" in line


def test_list_policies() -> None:
    p = gdbench("list", "policies")
    assert p.returncode == 0, p.stderr
    names = {line.split()[0]: line for line in p.stdout.splitlines() if line.strip()}
    assert {"scripted", "random"} <= set(names)
    assert "adapter=scripted" in names["scripted"]
    assert "adapter=random" in names["random"]


def test_doctor() -> None:
    p = gdbench("doctor")
    assert p.returncode == 0, p.stdout + p.stderr
    assert "GL backend:" in p.stdout
    assert "test render: ok" in p.stdout
    last = json.loads(p.stdout.strip().splitlines()[-1])
    assert last["render_ok"] is True
    assert last["backend"] in p.stdout.splitlines()[0]


def test_a_store_damaged_in_the_middle_is_repaired_and_resumed_to_the_same_numbers(run_w1: Path,
                                                                                    tmp_path: Path) -> None:
    """A line in the middle of episodes.jsonl damaged (bytes overwritten, as a bad disk or a copy does): a
    resume refuses with the line and the fix; `gdbench repair` keeps every valid episode byte for byte and
    sets the damaged line aside; the resume then re-runs that trial only, to the uninterrupted run's numbers."""
    run_dir = tmp_path / run_w1.name
    shutil.copytree(run_w1, run_dir)
    episodes = run_dir / "episodes.jsonl"
    lines = episodes.read_bytes().split(b"\n")
    assert len(lines) == 5 and lines[-1] == b""  # 4 episodes
    damaged = lines[1][:40] + b"\x00" * 25 + lines[1][65:]  # same length, garbage inside
    episodes.write_bytes(b"\n".join([lines[0], damaged, *lines[2:]]))
    lost = json.loads(lines[1])

    p = gdbench("run", "--resume", str(run_dir))
    assert p.returncode != 0 and "Traceback" not in p.stderr, p.stdout + p.stderr
    assert "line 2 is not a valid episode record" in p.stderr and "gdbench repair" in p.stderr, p.stderr
    assert episodes.read_bytes().split(b"\n")[1] == damaged  # nothing changed by the refusal

    fixed = gdbench("repair", str(run_dir))
    assert fixed.returncode == 0, fixed.stdout + fixed.stderr
    assert "kept 3 valid episodes" in fixed.stdout and "line 2" in fixed.stdout, fixed.stdout
    assert episodes.read_bytes() == b"\n".join([lines[0], *lines[2:]])  # the valid lines, byte for byte
    (aside,) = run_dir.glob("episodes.jsonl.corrupt-*")
    assert aside.read_bytes() == b"line 2: " + damaged + b"\n"

    done = gdbench("run", "--resume", str(run_dir))
    assert done.returncode == 0, done.stdout + done.stderr
    assert "(3 episodes already done)" in done.stdout
    assert _outcomes(run_dir) == _outcomes(run_w1)  # the lost trial ran again, to the same result
    assert _episodes(run_dir)[-1]["trial"] == lost["trial"] and _episodes(run_dir)[-1]["task"] == lost["task"]
    again = gdbench("repair", str(run_dir))
    assert again.returncode == 0 and "nothing to repair (4 valid episodes)" in again.stdout, again.stdout


def test_resume_unknown_run_exits_2(tmp_path: Path) -> None:
    p = gdbench("run", "--resume", str(tmp_path / "no_such_run"), "--out", str(tmp_path))
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    assert "Traceback" not in p.stderr
    assert "not a run directory" in p.stderr


def test_suite_without_init_states_exits_2(tmp_path: Path) -> None:
    suites = tmp_path / "suites"
    suites.mkdir()
    shutil.copy(REPO_DIR / "suites" / "libero_object.toml", suites / "libero_object.toml")
    p = gdbench("--suites-dir", str(suites), "run", "--suite", "libero_object", "--out", str(tmp_path / "out"))
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    assert "Traceback" not in p.stderr
    assert "no frozen init states for libero_object/" in p.stderr
    assert "gdbench plan --suite libero_object --write" in p.stderr
    assert not (tmp_path / "out").exists()


# ----------------------------------------------------------------------------- regressions


def test_resume_with_other_settings_exits_2(tmp_path: Path) -> None:
    p = gdbench("run", "--resume", str(tmp_path), "--suite", SUITE, "--trials", "3")
    assert p.returncode == 2 and "drop --suite, --trials" in p.stderr and "Traceback" not in p.stderr


def test_missing_suites_dir_exits_2(tmp_path: Path) -> None:
    p = gdbench("--suites-dir", str(tmp_path / "nope"), "list", "suites")
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    assert "nope" in p.stderr and "Traceback" not in p.stderr


def test_bad_policy_arg_value_exits_2(tmp_path: Path) -> None:
    p = gdbench("run", "--suite", SUITE, "--task", "table_center", "--trials", "1", "--workers", "1",
                "--policy-arg", "noise=abc", "--out", str(tmp_path / "out"))
    assert p.returncode == 2, (p.returncode, p.stderr[-2000:])
    assert "Traceback" not in p.stderr
    assert "noise" in p.stderr


def test_repeated_task_option(tmp_path: Path) -> None:
    p = gdbench("run", "--suite", SUITE, "--task", "table_center", "--task", "table_center", "--trials", "1",
                "--workers", "1", "--out", str(tmp_path / "out"))
    # either rejected up front (exit 2, nothing run) or de-duplicated (exit 0, one episode)
    if p.returncode == 2:
        assert "Traceback" not in p.stderr
        assert not _run_dirs(tmp_path / "out") or not _episodes(_run_dirs(tmp_path / "out")[0])
    else:
        assert p.returncode == 0, p.stderr
        (run_dir,) = _run_dirs(tmp_path / "out")
        assert [(e["task"], e["trial"]) for e in _episodes(run_dir)] == [("table_center", 0)]
