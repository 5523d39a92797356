"""Where gdbench finds its data folders (suites, policy cards, reference numbers)."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
REPO_DIR = PACKAGE_DIR.parent


def _data_dir(name: str, env: str) -> Path:
    if os.environ.get(env):
        return Path(os.environ[env])
    for candidate in (REPO_DIR / name, PACKAGE_DIR / "data" / name):
        if candidate.is_dir():
            return candidate
    return REPO_DIR / name


def suites_dir() -> Path:
    """``$GDBENCH_SUITES_DIR``, else the checkout's ``suites/``, else the installed package data."""
    return _data_dir("suites", "GDBENCH_SUITES_DIR")


def policies_dir() -> Path:
    """``$GDBENCH_POLICIES_DIR``, else the checkout's ``policies/``, else the installed package data."""
    return _data_dir("policies", "GDBENCH_POLICIES_DIR")


def ablations_dir() -> Path:
    """``$GDBENCH_ABLATIONS_DIR``, else the checkout's ``ablations/``, else the installed package data."""
    return _data_dir("ablations", "GDBENCH_ABLATIONS_DIR")


def reference_dir() -> Path:
    """Published numbers: ``$GDBENCH_REFERENCE_DIR``, else the checkout's ``results/reference/``,
    else the installed package data."""
    if os.environ.get("GDBENCH_REFERENCE_DIR"):
        return Path(os.environ["GDBENCH_REFERENCE_DIR"])
    for candidate in (REPO_DIR / "results" / "reference", PACKAGE_DIR / "data" / "reference"):
        if candidate.is_dir():
            return candidate
    return REPO_DIR / "results" / "reference"


def results_dir() -> Path:
    """Default results root: ``$GDBENCH_RESULTS_DIR`` or ``./results``."""
    return Path(os.environ.get("GDBENCH_RESULTS_DIR", "results"))


RUN_FILE = "run.json"  # a run folder's configuration and identity (written by the store)
EPISODES_FILE = "episodes.jsonl"  # a run folder's episode records, one JSON line each


def episode_actions_path(run_dir: str | os.PathLike[str], suite: str, task: str, trial: int) -> Path:
    """Where a run keeps the executed actions of one episode (written by the store, read by replay)."""
    return Path(run_dir) / "actions" / suite / task / f"{int(trial):03d}.npz"


def task_video_dir(run_dir: str | os.PathLike[str], suite: str, task: str) -> Path:
    """Folder of a task's episode videos in a run (``trial_003_success.mp4``, ...)."""
    return Path(run_dir) / "videos" / suite / task


def episode_video_path(run_dir: str | os.PathLike[str], suite: str, task: str, trial: int, outcome: str) -> Path:
    """The mp4 of one episode; ``outcome`` is ``success``, ``failure`` or ``error``."""
    return task_video_dir(run_dir, suite, task) / f"trial_{int(trial):03d}_{outcome}.mp4"


def episode_recording_path(run_dir: str | os.PathLike[str], suite: str, task: str, trial: int) -> Path:
    """The rerun recording (``.rrd``) of one episode in a run."""
    return Path(run_dir) / "recordings" / suite / task / f"{int(trial):03d}.rrd"


def git_revision(path: str | os.PathLike[str]) -> str | None:
    """Return the commit of the git work tree containing ``path`` (``+dirty`` if it has changes).

    Returns None if ``path`` is not in a git repository, the repository has no commit yet, or git
    is not available.
    """
    def run(*args: str) -> str | None:
        try:
            proc = subprocess.run(
                ["git", "-C", os.fspath(path), *args],
                capture_output=True, text=True, timeout=10, check=False,
            )
        except (OSError, subprocess.SubprocessError):
            return None
        return proc.stdout.strip() if proc.returncode == 0 else None

    rev = run("rev-parse", "--verify", "HEAD")
    if not rev:
        return None
    status = run("status", "--porcelain", "--untracked-files=no")
    return f"{rev}+dirty" if status else rev
