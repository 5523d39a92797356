"""A run whose disk fills up: on a real, small tmpfs, `gdbench run` hits ENOSPC, stops with a clear error and
exit code, leaves a store a resume can read (every line a whole record), and resumes to the uninterrupted
run's numbers once space is freed. Root mounts the tmpfs; elsewhere the test is skipped with the reason."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from gdbench.paths import REPO_DIR

CLI = [sys.executable, "-m", "gdbench.cli"]
RUN = ("run", "--suite", "libero_spatial", "--task", "on_stove", "--trials", "4", "--workers", "1")


def gdbench(*args: str) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("GDBENCH_")}
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=600, env=env, cwd=REPO_DIR,
                          check=False)


def _run_dir(out: Path) -> Path:
    (run_dir,) = [p for p in (out / "runs").iterdir() if p.is_dir()]
    return run_dir


def _outcomes(run_dir: Path) -> dict[tuple[str, int], tuple]:
    eps = [json.loads(x) for x in (run_dir / "episodes.jsonl").read_text().splitlines() if x.strip()]
    return {(e["task"], e["trial"]): (e["success"], e["steps"], e["final_state_hash"]) for e in eps}


def _bytes(path: Path) -> int:
    """What the files under ``path`` occupy, in the 4 KiB pages a tmpfs allocates."""
    return sum(-(-f.stat().st_size // 4096) * 4096 for f in path.rglob("*") if f.is_file())


@pytest.fixture()
def small_disk(tmp_path: Path) -> Iterator[Path]:
    disk = tmp_path / "disk"
    disk.mkdir()
    if shutil.which("mount") is None:
        pytest.skip("no mount command here to make a small tmpfs")
    made = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=8m", "tmpfs", str(disk)], capture_output=True,
                          text=True, check=False)
    if made.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here (needs root): {made.stderr.strip()}")
    try:
        yield disk
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)


def test_a_full_disk_stops_the_run_cleanly_and_a_resume_finishes_it(small_disk: Path, tmp_path: Path) -> None:
    ref = gdbench(*RUN, "--out", str(tmp_path / "ref"))
    assert ref.returncode == 0, ref.stderr
    ref_dir = _run_dir(tmp_path / "ref")
    total = _bytes(ref_dir)
    episodes = _bytes(ref_dir / "actions") + -(-(ref_dir / "episodes.jsonl").stat().st_size // 4096) * 4096
    # fill the disk so that the run's set-up and about half of its episodes fit
    st = os.statvfs(small_disk)
    free = st.f_bavail * st.f_frsize
    room = total - episodes // 2
    filler = small_disk / "filler"
    with open(filler, "wb") as f:
        f.write(b"\0" * (free - room))
    out = small_disk / "out"
    full = gdbench(*RUN, "--out", str(out))
    assert full.returncode != 0, full.stdout + full.stderr
    assert "Traceback" not in full.stderr and "No space left on device" in full.stderr, full.stderr
    run_dir = _run_dir(out)
    lines = (run_dir / "episodes.jsonl").read_bytes()
    assert lines == b"" or lines.endswith(b"\n")  # no torn line
    done = _outcomes(run_dir)  # every line parses
    assert len(done) < 4
    assert all(done[k] == v for k, v in _outcomes(ref_dir).items() if k in done)

    filler.unlink()  # space freed: the resume completes the run
    resumed = gdbench("run", "--resume", str(run_dir))
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert f"({len(done)} episode" in resumed.stdout
    assert _outcomes(run_dir) == _outcomes(ref_dir)
