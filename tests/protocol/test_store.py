"""Tests of the run results store (gdbench.protocol.store) on real files."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import warnings
from pathlib import Path

import pytest

from gdbench.protocol import store as store_mod
from gdbench.protocol.results import EpisodeError, EpisodeResult
from gdbench.protocol.store import (
    RunStore,
    StoreError,
    collect_versions,
    git_revision,
    machine_info,
    new_run_id,
)

CONFIG = {"suites": ["libero_spatial"], "tasks": None, "trials": 3, "policy": "scripted",
          "policy_args": {"noise": 0.0}, "workers": 2}
META = {"versions": {"gdbench": "0.1.0"}, "git_rev": "abc123", "machine": {"hostname": "h"}}


def ep(task: str = "t0", trial: int = 0, success: bool = True, error: bool = False) -> EpisodeResult:
    """A small episode record."""
    return EpisodeResult(
        suite="libero_spatial", suite_version="1", task=task, trial=trial, seed=100 + trial,
        init_state_hash="h0", policy="scripted", policy_seed=7, success=success and not error,
        steps=42, subgoals={"grasped": True}, subgoals_ever={"grasped": True}, wall_time_s=1.5,
        error=EpisodeError("RuntimeError", "boom", "policy", "tb") if error else None,
    )


def make(tmp_path: Path, run_id: str = "r1") -> RunStore:
    """Create a run with fixed metadata."""
    return RunStore.create(tmp_path, run_id, CONFIG, **META)


def test_new_run_id_format_unique_and_sortable() -> None:
    a = new_run_id("libero_spatial-scripted")
    assert re.fullmatch(r"\d{8}-\d{6}-libero_spatial-scripted-[0-9a-f]{4}", a)
    assert re.fullmatch(r"\d{8}-\d{6}-a_b-[0-9a-f]{4}", new_run_id("a b/"))
    ids = {new_run_id("x") for _ in range(50)}
    assert len(ids) > 40  # random suffix; collisions within one second are rare
    b = new_run_id("aaa")
    assert a[:15] <= b[:15]  # the UTC timestamp prefix sorts chronologically


def test_create_writes_run_json(tmp_path: Path) -> None:
    s = make(tmp_path)
    run_dir = tmp_path / "runs" / "r1"
    assert s.run_dir == run_dir
    meta = json.loads((run_dir / "run.json").read_text())
    assert meta["config"] == CONFIG
    assert meta["run_id"] == "r1"
    assert meta["versions"] == {"gdbench": "0.1.0"}
    assert meta["git_revision"] == "abc123"
    assert meta["machine"] == {"hostname": "h"}
    assert "created" in meta
    assert (run_dir / "episodes.jsonl").read_bytes() == b""
    assert sorted(p.name for p in run_dir.iterdir()) == ["episodes.jsonl", "run.json"]  # no temp files
    assert RunStore.open(run_dir).config == CONFIG


def test_create_collects_metadata_by_default(tmp_path: Path) -> None:
    s = RunStore.create(tmp_path, "r", {"policy": "p"})
    meta = json.loads((s.run_dir / "run.json").read_text())
    assert set(meta["machine"]) >= {"hostname", "platform", "cpu_count", "python"}
    assert "numpy" in meta["versions"]
    assert "git_revision" in meta


def test_run_json_write_is_atomic(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """If the final rename fails, neither run.json nor a temp file is left behind."""
    def fail(src: str, dst: str) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(store_mod.os, "replace", fail)
    with pytest.raises(StoreError, match="No space left"):
        make(tmp_path)
    run_dir = tmp_path / "runs" / "r1"
    assert not run_dir.exists() or list(run_dir.iterdir()) == []


def test_create_existing_fails(tmp_path: Path) -> None:
    make(tmp_path)
    with pytest.raises(StoreError, match=r"runs/r1.*already exists"):
        make(tmp_path)


def test_create_unwritable_fails(tmp_path: Path) -> None:
    if os.geteuid() == 0:  # root ignores permission bits: put the root under a regular file
        (tmp_path / "afile").write_text("x")
        root = tmp_path / "afile"
    else:
        root = tmp_path / "ro"
        root.mkdir()
        root.chmod(0o500)
    try:
        with pytest.raises(StoreError) as info:
            RunStore.create(root, "r1", CONFIG, **META)
    finally:
        if root.is_dir():
            root.chmod(0o700)
    msg = str(info.value)
    assert str(root / "runs") in msg
    assert "Not a directory" in msg or "Permission denied" in msg


def test_config_not_serializable(tmp_path: Path) -> None:
    with pytest.raises(StoreError, match="not JSON-serializable"):
        RunStore.create(tmp_path, "r", {"policy": object()}, **META)
    assert not (tmp_path / "runs" / "r").exists()


def test_open_missing_run_json(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    with pytest.raises(StoreError, match=r"empty.*no run\.json"):
        RunStore.open(tmp_path / "empty")
    with pytest.raises(StoreError, match="nope"):
        RunStore.open(tmp_path / "nope")


def test_append_load_roundtrip(tmp_path: Path) -> None:
    s = make(tmp_path)
    eps = [ep("t0", 0), ep("t0", 1, success=False), ep("t1", 0, error=True)]
    for e in eps:
        s.append(e)
    lines = s.episodes_path.read_text().splitlines()
    assert len(lines) == 3
    assert json.loads(lines[2])["error"]["type"] == "RuntimeError"
    reopened = RunStore.open(s.run_dir)
    assert reopened.load() == eps
    assert reopened.done_keys() == {("libero_spatial", "t0", 0), ("libero_spatial", "t0", 1)}
    assert reopened.done_keys(include_errors=True) == {("libero_spatial", "t0", 0), ("libero_spatial", "t0", 1),
                                                       ("libero_spatial", "t1", 0)}


def test_a_rerun_supersedes_an_error_which_stays_in_the_file(tmp_path: Path) -> None:
    s = make(tmp_path)
    s.append(ep("t1", 0, error=True))
    s.append(ep("t1", 0, error=True))  # failed again
    retry = ep("t1", 0)
    s.append(retry)
    with pytest.raises(StoreError, match="already recorded"):
        s.append(ep("t1", 0))
    lines = s.episodes_path.read_text().splitlines()
    assert len(lines) == 3 and json.loads(lines[0])["error"] is not None
    reopened = RunStore.open(s.run_dir)
    assert reopened.load() == [retry]
    assert reopened.done_keys() == {("libero_spatial", "t1", 0)}


def test_append_duplicate_key_refused(tmp_path: Path) -> None:
    s = make(tmp_path)
    s.append(ep("t0", 0))
    with pytest.raises(StoreError, match="already recorded"):
        s.append(ep("t0", 0, success=False))
    with pytest.raises(StoreError, match="already recorded"):
        RunStore.open(s.run_dir).append(ep("t0", 0))
    assert len(s.episodes_path.read_text().splitlines()) == 1


def test_partial_trailing_line_repaired_on_resume(tmp_path: Path) -> None:
    s = make(tmp_path)
    s.append(ep("t0", 0))
    s.append(ep("t0", 1))
    good = s.episodes_path.read_bytes()
    partial = json.dumps(ep("t0", 2).to_json()).encode()[:37]
    with open(s.episodes_path, "ab") as f:  # killed mid-write
        f.write(partial)

    with pytest.warns(RuntimeWarning, match="partial last line"):
        resumed = RunStore.open(s.run_dir)
    assert s.episodes_path.read_bytes() == good
    corrupt = list(s.run_dir.glob("episodes.jsonl.corrupt-*"))
    assert len(corrupt) == 1 and corrupt[0].read_bytes() == partial
    assert resumed.done_keys() == {("libero_spatial", "t0", 0), ("libero_spatial", "t0", 1)}

    resumed.append(ep("t0", 2))
    final = RunStore.open(s.run_dir).load()
    assert [e.trial for e in final] == [0, 1, 2]  # every episode exactly once
    assert len(s.episodes_path.read_text().splitlines()) == 3


def test_complete_last_line_without_newline_is_kept(tmp_path: Path) -> None:
    s = make(tmp_path)
    s.episodes_path.write_text(json.dumps(ep("t0", 0).to_json()))  # newline never written
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        resumed = RunStore.open(s.run_dir)
    resumed.append(ep("t0", 1))
    assert [e.trial for e in RunStore.open(s.run_dir).load()] == [0, 1]
    assert not list(s.run_dir.glob("*.corrupt-*"))


def test_open_without_repair_does_not_modify(tmp_path: Path) -> None:
    s = make(tmp_path)
    s.append(ep("t0", 0))
    with open(s.episodes_path, "ab") as f:
        f.write(b'{"suite": "lib')
    before = s.episodes_path.read_bytes()
    ro = RunStore.open(s.run_dir, repair=False)
    with pytest.warns(RuntimeWarning, match="ignoring a partial last line"):
        assert [e.trial for e in ro.load()] == [0]
    assert s.episodes_path.read_bytes() == before
    assert not list(s.run_dir.glob("*.corrupt-*"))


def test_corrupt_middle_line_is_an_error(tmp_path: Path) -> None:
    s = make(tmp_path)
    s.append(ep("t0", 0))
    with open(s.episodes_path, "ab") as f:
        f.write(b"garbage\n")
    s.append(ep("t0", 1))
    with pytest.raises(StoreError, match="line 2"):
        RunStore.open(s.run_dir)


def test_repair_damage_keeps_every_valid_line_and_sets_the_rest_aside(tmp_path: Path) -> None:
    s = make(tmp_path)
    for i in range(4):
        s.append(ep("t0", i))
    good = s.episodes_path.read_bytes().split(b"\n")
    with open(s.episodes_path, "wb") as f:  # line 2 damaged, a garbage line 4, a torn tail
        f.write(b"\n".join([good[0], b'{"suite": broken', good[2], b"\xff\xfe", good[3], b'{"half'])) 
    with pytest.raises(StoreError, match=r"line 2 .*gdbench repair"):
        RunStore.open(s.run_dir)
    store = RunStore.open(s.run_dir, repair=False, lock=True)
    kept, bad, aside = store.repair_damage()
    store.release()
    assert (kept, bad) == (3, [2, 4, 6])
    assert s.episodes_path.read_bytes() == b"\n".join([good[0], good[2], good[3]]) + b"\n"
    assert aside is not None and aside.read_bytes() == b'line 2: {"suite": broken\nline 4: \xff\xfe\nline 6: {"half\n'
    assert [e.trial for e in RunStore.open(s.run_dir).load()] == [0, 2, 3]
    again = RunStore.open(s.run_dir, lock=True)
    assert again.repair_damage() == (3, [], None)
    again.append(ep("t0", 1))  # the store takes appends after a repair
    assert sorted(e.trial for e in RunStore.open(s.run_dir).load()) == [0, 1, 2, 3]


def test_duplicate_keys_keep_first_and_warn(tmp_path: Path) -> None:
    s = make(tmp_path)
    s.append(ep("t0", 0, success=True))
    s.append(ep("t0", 1))
    with open(s.episodes_path, "a") as f:  # e.g. two processes wrote the same episode
        f.write(json.dumps(ep("t0", 0, success=False).to_json()) + "\n")
    with pytest.warns(RuntimeWarning, match="1 duplicate"):
        loaded = RunStore.open(s.run_dir).load()
    assert [(e.trial, e.success) for e in loaded] == [(0, True), (1, True)]


def test_metadata_helpers(tmp_path: Path) -> None:
    v = collect_versions(["pytest", "surely-not-a-real-package-xyz"])
    assert re.match(r"\d+\.\d+", v["pytest"])
    assert v["surely-not-a-real-package-xyz"] == "not installed"
    assert git_revision(tmp_path) is None
    info = machine_info()
    assert isinstance(info["hostname"], str) and info["cpu_count"] == os.cpu_count()
    assert info["python"].startswith("3.")


@pytest.mark.skipif(shutil.which("git") is None, reason="git not installed")
def test_git_revision_of_a_repo(tmp_path: Path) -> None:
    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(tmp_path), "-c", "user.name=t", "-c", "user.email=t@t",
                               *args], check=True, capture_output=True, text=True).stdout.strip()

    git("init", "-q")
    assert git_revision(tmp_path) is None  # no commit yet
    (tmp_path / "f.txt").write_text("a")
    git("add", "f.txt")
    git("commit", "-q", "-m", "c")
    sha = git("rev-parse", "HEAD")
    assert git_revision(tmp_path) == sha
    (tmp_path / "f.txt").write_text("b")
    assert git_revision(tmp_path) == sha + "+dirty"
