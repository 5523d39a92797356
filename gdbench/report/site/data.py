"""What the site shows, read from run folders: each run with its files, its benchmark family, its
leaderboard rows, and the pairs of runs that evaluated the same trials.

Runs are read as every report reads them (:class:`gdbench.protocol.store.RunStore`, read-only;
:func:`gdbench.report.load.run_info` and :func:`~gdbench.report.load.row_labels`); a run's episode
videos, rerun recordings and kept actions are found by their paths (:mod:`gdbench.paths`).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import tomllib
from collections import defaultdict
from dataclasses import dataclass, field
from datetime import UTC, datetime
from functools import cached_property
from pathlib import Path
from typing import Any

from gdbench.protocol.results import EpisodeResult
from gdbench.protocol.store import EPISODES_FILE, RUN_FILE, RunStore
from gdbench.report.aggregate import Stats
from gdbench.report.benchmarks import (
    LIBERO_PRO,
    OFFICIAL_LIBERO,
    PROCEDURAL_LIBERO,
    PROCEDURAL_ROBOCASA,
    SUITES,
    suite_info,
    suite_order,
    suite_title,
)
from gdbench.report.load import Reference, Run, RunInfo, load_reference, open_run, row_labels, run_info

Key = tuple[str, str, int]

# ----------------------------------------------------------------------------- benchmark families


@dataclass(frozen=True)
class Family:
    """A leaderboard: the runs of one benchmark, never beside another's."""

    key: str  # file stem of its page (leaderboard-<key>.html)
    title: str
    note: str  # said at the top of its page
    comparable: bool  # published numbers of the benchmark may be printed beside its measured rows


FAMILIES = (
    Family("official_libero", OFFICIAL_LIBERO.title,
           "The official LIBERO benchmark's scenes and init states (robosuite 1.4, its own interpreter): comparable "
           "with published LIBERO numbers; the paper's reported rows are marked as reported.", True),
    Family("libero_pro", LIBERO_PRO.title,
           "LIBERO-PRO's perturbed official LIBERO suites (official_libero_<base>_<kind>). The published LIBERO-PRO "
           "numbers were measured on LIBERO-PRO's own perturbation sets and are shown apart, not as rows.", True),
    Family("procedural_libero", PROCEDURAL_LIBERO.title, PROCEDURAL_LIBERO.note + ". No published row is shown here.",
           False),
    Family("metaworld", "Meta-World (v3)",
           "Meta-World's own v3 environments (MT10 / MT50 tasks, ML1-style single tasks), trial i the configuration "
           "the package's task sampling draws for its seed.", True),
    Family("kitchens", PROCEDURAL_ROBOCASA.title,
           PROCEDURAL_ROBOCASA.note + ". The paper's Human-50 rows were measured on RoboCasa's own kitchens: they "
           "are shown apart, in a table of their own.", False),
    Family("other", "Other suites", "Suites of no benchmark gdbench's reports know (each suite's own numbers).", False),
)
FAMILY = {f.key: f for f in FAMILIES}


def family_of(suite: str, declared: str = "") -> Family:
    """The family of a suite: the benchmark :mod:`gdbench.report.benchmarks` names for it, else the family
    its suite file declares (``[suite] family``: ``metaworld``, ``robocasa``), else ``other``."""
    info = suite_info(suite)
    if info is not None:
        return FAMILY[{OFFICIAL_LIBERO: "official_libero", LIBERO_PRO: "libero_pro",
                       PROCEDURAL_LIBERO: "procedural_libero", PROCEDURAL_ROBOCASA: "kitchens"}[info.benchmark]]
    if declared == "metaworld":
        return FAMILY["metaworld"]
    if declared == "robocasa":  # gdbench's kitchens are procedural (gdbench.sim.kitchen)
        return FAMILY["kitchens"]
    return FAMILY["other"]


# ----------------------------------------------------------------------------- names on disk


def slug(text: str) -> str:
    """A file-name-safe form of a run id, suite or task name (unchanged when already safe; otherwise the
    unsafe characters replaced and a short hash of the name added, so two names never share a file)."""
    clean = re.sub(r"[^A-Za-z0-9_.-]+", "_", text).lstrip(".") or "_"
    return clean if clean == text else f"{clean}-{hashlib.sha1(text.encode()).hexdigest()[:6]}"


def outcome(result: EpisodeResult) -> str:
    """``success``, ``failure`` or ``error`` (as the run's video file names say)."""
    return "error" if result.error is not None else "success" if result.success else "failure"


# ----------------------------------------------------------------------------- a run


@dataclass
class SiteRun:
    """One run as the site shows it."""

    info: RunInfo
    results: list[EpisodeResult]
    meta: dict[str, Any]  # run.json as written
    slug: str  # its folder in the site: runs/<slug>/
    label: str  # its row label in tables (the run's label, or the label with what tells its policy apart)
    declared_family: str  # [suite] family of the run's copy of its suite file ("" when none)
    files: list[tuple[str, int, int]]  # (path in the run, size, mtime_ns) of what its pages show
    videos: dict[Key, Path] = field(default_factory=dict)
    recordings: dict[Key, Path] = field(default_factory=dict)
    actions: dict[Key, Path] = field(default_factory=dict)

    @cached_property
    def resolved_dir(self) -> Path:
        """The run's folder as an absolute path (commands on its pages name it)."""
        return self.info.run_dir.resolve()

    @property
    def run(self) -> Run:
        return Run(self.info, self.results)

    @property
    def config(self) -> dict[str, Any]:
        return self.meta.get("config") or {}

    @property
    def suites(self) -> list[str]:
        found = {r.suite for r in self.results} or ({self.info.suite} if self.info.suite else set())
        return sorted(found, key=suite_order)

    @property
    def created_text(self) -> str:
        return datetime.fromtimestamp(self.info.created, UTC).strftime("%Y-%m-%d %H:%M")

    @cached_property
    def by_key(self) -> dict[Key, EpisodeResult]:
        return {r.key: r for r in self.results}

    @property
    def stats(self) -> Stats:
        return Stats(sum(bool(r.success and r.error is None) for r in self.results), len(self.results),
                     sum(r.error is not None for r in self.results))

    @property
    def conditions(self) -> str:
        """What the run changed from the clean, synchronous protocol ("" for nothing)."""
        parts = list(self.info.perturbations)
        lat = self.config.get("latency") or {}
        if lat.get("execution", "sync") != "sync" and str(lat.get("model", "0")) not in ("0", "fixed:0"):
            parts.append(f"latency {lat.get('model')} ({lat.get('execution')})")
        return ", ".join(parts)

    def fingerprint(self, builder: str) -> str:
        """What the run's pages are made from: its files as they are now, its label and the site's code."""
        return hashlib.sha256(json.dumps([builder, self.label, self.files]).encode()).hexdigest()


def _declared_family(run_dir: Path) -> str:
    try:
        data = tomllib.loads((run_dir / "sources" / "suite.toml").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return ""
    fam = data.get("suite", {}).get("family", "")
    return fam if isinstance(fam, str) else ""


_TRIAL = re.compile(r"^(?:trial_)?(\d+)(?:_[a-z]+)?$")


def _scan(run_dir: Path) -> tuple[list[tuple[str, int, int]], dict[str, dict[Key, Path]]]:
    """Stat run.json, episodes.jsonl and every file under videos/, recordings/ and actions/; each of those
    folders' files by episode key (``<folder>/<suite>/<task>/<trial file>``)."""
    files: list[tuple[str, int, int]] = []
    for name in (RUN_FILE, EPISODES_FILE):
        try:
            st = os.stat(run_dir / name)
            files.append((name, st.st_size, st.st_mtime_ns))
        except OSError:
            files.append((name, -1, 0))
    found: dict[str, dict[Key, Path]] = {"videos": {}, "recordings": {}, "actions": {}}
    for sub, ext in (("videos", ".mp4"), ("recordings", ".rrd"), ("actions", ".npz")):
        top = run_dir / sub
        if not top.is_dir():
            continue
        for suite_dir in sorted(p for p in top.iterdir() if p.is_dir()):
            for task_dir in sorted(p for p in suite_dir.iterdir() if p.is_dir()):
                with os.scandir(task_dir) as it:
                    for entry in sorted(it, key=lambda e: e.name):
                        if entry.name.startswith(".") or not entry.name.endswith(ext) or not entry.is_file():
                            continue
                        m = _TRIAL.match(entry.name[: -len(ext)])
                        if m is None:
                            continue
                        st = entry.stat()
                        files.append((f"{sub}/{suite_dir.name}/{task_dir.name}/{entry.name}", st.st_size,
                                      st.st_mtime_ns))
                        found[sub][(suite_dir.name, task_dir.name, int(m.group(1)))] = Path(entry.path)
    return files, found


def read_runs(run_dirs: list[Path]) -> list[SiteRun]:
    """Every run (read-only), with its row label, its site folder name and its files."""
    loaded: list[tuple[RunStore, RunInfo, list[EpisodeResult]]] = []
    for run_dir in run_dirs:
        store, results = open_run(run_dir)
        loaded.append((store, run_info(store), results))
    labels = row_labels([info for _, info, _ in loaded])
    out: list[SiteRun] = []
    used: set[str] = set()
    for store, info, results in sorted(loaded, key=lambda x: (x[1].created, x[1].run_id)):
        name = slug(info.run_id)
        if name in used:  # the same run id in two folders
            name = f"{name}-{hashlib.sha1(str(info.run_dir.resolve()).encode()).hexdigest()[:8]}"
        used.add(name)
        files, found = _scan(info.run_dir)
        label = labels.get(info.run_dir) or info.policy or (results[0].policy if results else info.run_id)
        out.append(SiteRun(info, results, store.meta, name, label, _declared_family(info.run_dir), files,
                           found["videos"], found["recordings"], found["actions"]))
    return out


# ----------------------------------------------------------------------------- leaderboard rows


@dataclass(frozen=True)
class BoardRow:
    """One row of a leaderboard: a run on a suite (measured), or a published number (reported)."""

    policy: str
    suite: str
    suite_title: str
    rate: float | None
    ci: tuple[float, float] | None
    successes: int | None
    trials: int | None
    errors: int | None
    expected: int | None  # the trials the suite's protocol asks for
    conditions: str
    identity: str
    run: SiteRun | None  # None for a reported row
    source: str = ""  # a reported row's source
    created: str = ""

    @property
    def reported(self) -> bool:
        return self.run is None

    @property
    def short(self) -> bool:
        return self.trials is not None and self.expected is not None and self.trials < self.expected


def board_rows(runs: list[SiteRun]) -> dict[str, list[BoardRow]]:
    """Per family key, one measured row per run and suite, most recent first."""
    out: dict[str, list[BoardRow]] = defaultdict(list)
    for run in reversed(runs):
        for suite in run.suites:
            mine = [r for r in run.results if r.suite == suite]
            k = sum(bool(r.success and r.error is None) for r in mine)
            stats = Stats(k, len(mine), sum(r.error is not None for r in mine))
            proto = run.info.protocol if suite == run.info.suite else None
            expected = proto.trials * len(proto.tasks) if proto is not None else None
            out[family_of(suite, run.declared_family).key].append(BoardRow(
                run.label, suite, suite_title(suite), stats.rate if stats.trials else None,
                stats.ci if stats.trials else None, stats.successes, stats.trials, stats.errors, expected,
                run.conditions, str(run.config.get("policy_identity") or ""), run, created=run.created_text))
    return out


def reported_rows(reference_dir: Path | None) -> list[BoardRow]:
    """The paper's reported rows of the official LIBERO suites (``libero.csv``: one per method and suite),
    for the official LIBERO leaderboard; [] without the file."""
    if reference_dir is None or not (reference_dir / "libero.csv").is_file():
        return []
    by_key = {s.reference_key: s.name for s in SUITES.values() if s.benchmark is OFFICIAL_LIBERO and s.reference_key}
    refs: list[Reference] = load_reference(reference_dir / "libero.csv")
    return [BoardRow(f"{r.method} (reported)", by_key[k], suite_title(by_key[k]), v, None, None, None, None, None, "",
                     "", None, source=r.source)
            for r in refs for k, v in r.values.items() if k in by_key]


# ----------------------------------------------------------------------------- pairs of runs

MAX_ALL_PAIRS = 8  # runs of one trial set compared pairwise; a larger set: each run with the earliest


def trial_set(run: SiteRun) -> str:
    """What two runs must share to be paired: every (suite, task, trial) and its init-state hash."""
    return hashlib.sha256(json.dumps(sorted([*r.key, r.init_state_hash] for r in run.results)).encode()).hexdigest()


def compare_pairs(runs: list[SiteRun]) -> list[tuple[SiteRun, SiteRun]]:
    """Pairs (A earlier, B later) of runs that evaluated exactly the same trials from the same init states:
    every pair in a set of up to :data:`MAX_ALL_PAIRS` runs, else each run with the set's earliest."""
    groups: dict[str, list[SiteRun]] = defaultdict(list)
    for run in runs:  # runs come sorted by time
        if run.results:
            groups[trial_set(run)].append(run)
    pairs: list[tuple[SiteRun, SiteRun]] = []
    for members in groups.values():
        if len(members) <= MAX_ALL_PAIRS:
            pairs += [(a, b) for i, a in enumerate(members) for b in members[i + 1:]]
        else:
            pairs += [(members[0], b) for b in members[1:]]
    return pairs
