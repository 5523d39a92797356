"""Find stored runs and read them, through :class:`gdbench.protocol.store.RunStore` only.

Typical use::

    runs = load_runs(find_runs([Path("results/runs")]))
    agg = aggregate(episodes_of(runs))          # gdbench.report.aggregate
    protocols = protocols_of(runs)

A run's configuration (``run.json`` ``config``) is read in one place, :func:`run_info`, which
turns it into what reports need (the policy's name in tables, what tells its policy apart from
another's, the suite, its protocol). Published numbers (``results/reference/*.csv``) are read by
:func:`load_reference`.

Each run's row in tables is its label (``config.policy``; see :mod:`gdbench.protocol.labels`),
except when runs of one label evaluated different policies (runs written before labels said more,
the same ``--label`` given twice): never pooled into one row, each such policy gets a row of its own,
the label with what tells it apart (:func:`row_labels`), and the tables say which runs each row holds.
"""

from __future__ import annotations

import csv
import os
from collections import defaultdict
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

from gdbench.errors import ReportError, StoreError
from gdbench.fingerprint import served_fingerprint
from gdbench.protocol.config import SuiteProtocol as Protocol
from gdbench.protocol.labels import MISSING, differing, policy_distinctions
from gdbench.protocol.results import EpisodeResult
from gdbench.protocol.store import RUN_FILE, RunStore


@dataclass(frozen=True)
class RunInfo:
    """What reports know of a run besides its episodes."""

    run_id: str
    run_dir: Path
    created: float  # POSIX time of the run: run.json "created", else the directory's mtime
    policy: str | None  # the policy's name in tables (None: take each episode's own)
    suite: str | None
    protocol: Protocol | None  # None for a run written before run.json recorded it
    # what tells its policy apart (gdbench.protocol.labels.policy_distinctions; {} for a run of another tool)
    distinctions: dict[str, str] = field(default_factory=dict)
    # the run's perturbations as recorded (run.json config.perturbations: "axis=level" strings; () = clean)
    perturbations: tuple[str, ...] = ()
    # a served policy whose server named nothing it serves: its numbers cannot be tied to a checkpoint
    unverifiable: bool = False
    # a checkpoint trained here (gdbench ablate --train): what trained it and its budget ("" otherwise)
    trained: str = ""


@dataclass(frozen=True)
class Run:
    """One stored run, read."""

    info: RunInfo
    results: list[EpisodeResult]


@dataclass(frozen=True)
class RunEpisode:
    """One episode together with the run it came from."""

    result: EpisodeResult
    policy: str  # the row label: the run's policy name (the episode's own ``policy`` if the run has none)
    run_id: str
    run_dir: Path
    created: float  # POSIX time of the run
    run_label: str = ""  # the run's own label when ``policy`` adds what tells it apart ("": the same)
    trained: str = ""  # RunInfo.trained of its run


# ----------------------------------------------------------------------------- finding runs


def find_runs(paths: list[Path]) -> list[Path]:
    """Return run directories: each path is a run dir or a folder searched recursively for run dirs.

    Raises :class:`ReportError` naming the path if it does not exist or contains no run.
    """
    found: list[Path] = []
    seen: set[Path] = set()
    for raw in paths:
        path = Path(raw)
        if not path.exists():
            raise ReportError(f"path does not exist: {path}")
        if path.is_file() and path.name == RUN_FILE:
            runs = [path.parent]
        elif path.is_dir() and (path / RUN_FILE).is_file():
            runs = [path]
        elif path.is_dir():
            runs = sorted(p.parent for p in path.rglob(RUN_FILE) if p.is_file())
        else:
            runs = []
        if not runs:
            raise ReportError(f"no run directory (a folder with {RUN_FILE}) found at {path}")
        for run in runs:
            resolved = run.resolve()
            if resolved not in seen:
                seen.add(resolved)
                found.append(run)
    return found


def resolve_run(ref: str, runs_root: Path) -> Path:
    """A run named on the command line: a run directory, else a run id under ``runs_root``."""
    path = Path(ref)
    if (path / RUN_FILE).is_file() or not (runs_root / ref).is_dir():
        return path
    return runs_root / ref


# ----------------------------------------------------------------------------- reading runs


def _run_time(store: RunStore) -> float:
    """POSIX time of a run, from run.json ``created`` or else the directory's mtime."""
    if store.created:
        try:
            return datetime.fromisoformat(store.created).timestamp()
        except ValueError:
            pass
    return os.stat(store.run_dir).st_mtime


def run_info(store: RunStore) -> RunInfo:
    """What reports need of a run. The only function that reads the run's configuration: the typed
    :class:`~gdbench.protocol.config.RunConfig`; a run folder written by another tool with only a
    ``policy`` label in its config is read for that label alone."""
    perturbations = _perturbations(store)
    if not {"suite", "tasks", "trials"} <= store.config.keys():
        raw = store.config.get("policy")
        label = str(raw) if raw not in (None, "") else None
        return RunInfo(store.run_id, store.run_dir, _run_time(store), label, None, None, perturbations=perturbations)
    try:
        cfg = store.run_config
    except StoreError as exc:  # a gdbench run whose configuration is damaged: say so, never guess
        raise ReportError(str(exc)) from exc
    server = cfg.policy_server
    unverifiable = bool(server.get("url")) and not served_fingerprint(server.get("metadata") or {})
    return RunInfo(store.run_id, store.run_dir, _run_time(store), cfg.policy or None, cfg.suite, cfg.protocol,
                   policy_distinctions(cfg), perturbations, unverifiable, trained_here(store.meta.get("provenance")))


def demos_in(data: Any) -> int | None:
    """The demos a checkpoint's provenance ``data`` (its demo files' records) counts; None unrecorded."""
    if not isinstance(data, list):
        return None
    return sum(d["demos"] for d in data if isinstance(d, dict) and isinstance(d.get("demos"), int))


def trained_here(prov: Any) -> str:
    """What a run's ``provenance`` (recorded by ``gdbench ablate --train`` for a checkpoint it trained)
    says of how the checkpoint was made, for a table's note: who trained it, the budget, the wall time
    and device, the data digest; "" for a run of a checkpoint not trained here."""
    if not isinstance(prov, dict) or not prov:
        return ""
    kind = str(prov.get("variant", "unknown"))
    how = f"LeRobot's lerobot-train ({kind})" if kind.startswith("lerobot:") else f"gdbench's native trainer ({kind})"
    steps, batch, samples = prov.get("action_steps"), prov.get("batch"), prov.get("samples")
    budget = f"{steps:,} steps" if isinstance(steps, int) else "unknown steps"
    if isinstance(batch, int) and isinstance(samples, int):
        budget += f" x batch {batch} ({samples:,} samples)"
    stage1 = prov.get("stage1_steps")
    if isinstance(stage1, int) and stage1:
        budget += f" + {stage1:,} Stage I steps"
    wall = prov.get("wall_time_s")
    cost = f"{wall / 3600:.1f} h" if isinstance(wall, int | float) and wall >= 360 else (
        f"{wall:.0f} s" if isinstance(wall, int | float) else "unknown time")
    demos = demos_in(prov.get("data"))
    return (f"trained here by {how}: {budget}, {cost} on {prov.get('device', 'unknown')}"
            + (f", {demos} demos" if demos else "") + f", seed {prov.get('seed', 'unknown')}")


def _perturbations(store: RunStore) -> tuple[str, ...]:
    """``config.perturbations`` of run.json ("axis=level" strings; absent, null or [] -> a clean run)."""
    raw = store.config.get("perturbations") or ()
    if isinstance(raw, str) or not all(isinstance(p, str) for p in raw):
        raise ReportError(f"{store.run_dir / RUN_FILE}: config.perturbations must be a list of 'axis=level' "
                          f"strings, got {raw!r}")
    return tuple(raw)


def open_run(run_dir: Path) -> tuple[RunStore, list[EpisodeResult]]:
    """A run's store (read-only, never repaired) and its episodes; a damaged run is a ReportError. A partial
    last line (a run still being written, or killed) is skipped with a warning."""
    try:
        store = RunStore.open(run_dir, repair=False)
        return store, store.load()
    except StoreError as exc:
        raise ReportError(str(exc)) from exc


def load_runs(run_dirs: list[Path]) -> list[Run]:
    """Read every run (read-only; see :func:`open_run`)."""
    out = []
    for run_dir in run_dirs:
        store, results = open_run(run_dir)
        out.append(Run(run_info(store), results))
    return out


def row_labels(infos: list[RunInfo]) -> dict[Path, str]:
    """The row label of each run (by its directory) whose label is shared with runs of a different policy
    (other distinctions): the label, then in brackets what differs between those policies,
    ``gaussiandream-native [checkpoint=ckpt/b]``. Runs of one label and one policy (its suites, its
    shards, a re-run) keep the label and share its row; a run not listed keeps its own label."""
    by_label: dict[str, list[RunInfo]] = defaultdict(list)
    for info in infos:
        if info.policy is not None:
            by_label[info.policy].append(info)
    out: dict[Path, str] = {}
    for label, members in by_label.items():
        policies: dict[tuple[tuple[str, str], ...], list[RunInfo]] = {}
        for info in sorted(members, key=lambda i: (i.created, i.run_id)):  # the earliest policy first
            policies.setdefault(tuple(sorted(info.distinctions.items())), []).append(info)
        if len(policies) < 2:
            continue
        kinds = [dict(k) for k in policies]
        keys = differing(kinds)
        names = [f"{label} [{', '.join(f'{k}={d.get(k, MISSING)}' for k in keys)}]" for d in kinds]
        if len(set(names)) < len(names):  # values that print alike
            names = [f"{n} #{i}" for i, n in enumerate(names, start=1)]
        for name, runs in zip(names, policies.values(), strict=True):
            out.update((info.run_dir, name) for info in runs)
    return out


def episodes_of(runs: list[Run]) -> list[RunEpisode]:
    """Every episode of the runs, tagged with its row label (:func:`row_labels`), its run's id and time."""
    rows = row_labels([run.info for run in runs])
    out = []
    for run in runs:
        i = run.info
        row = rows.get(i.run_dir)
        out += [RunEpisode(r, row or i.policy or r.policy, i.run_id, i.run_dir, i.created,
                           (i.policy or r.policy) if row else "", i.trained) for r in run.results]
    return out


def protocols_of(runs: list[Run]) -> dict[str, Protocol]:
    """Each suite's protocol, from the first run of the suite that records one."""
    out: dict[str, Protocol] = {}
    for run in runs:
        if run.info.suite and run.info.protocol is not None and run.info.suite not in out:
            out[run.info.suite] = run.info.protocol
    return out


def load_episodes(run_dirs: list[Path]) -> list[RunEpisode]:
    """:func:`episodes_of` the runs in ``run_dirs``."""
    return episodes_of(load_runs(run_dirs))


def load_protocols(run_dirs: list[Path]) -> dict[str, Protocol]:
    """:func:`protocols_of` the runs in ``run_dirs``."""
    return protocols_of(load_runs(run_dirs))


# ----------------------------------------------------------------------------- published numbers


@dataclass(frozen=True)
class Reference:
    method: str
    values: dict[str, float]  # column key -> rate (fraction)
    source: str


def load_reference(path: Path, key: str = "method", columns: tuple[str, ...] | None = None) -> list[Reference]:
    """Read a reference CSV: a ``key`` column naming the row, one column per table column (percent),
    an optional ``average`` and ``source``; only ``columns`` are read when given."""
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
    except OSError as exc:
        raise ReportError(f"cannot read reference numbers {path}: {exc.strerror or exc}") from exc
    out = []
    for i, row in enumerate(rows, start=2):
        if not row.get(key):
            raise ReportError(f"{path}:{i}: missing {key!r}")
        values = {}
        for k, v in row.items():
            if k in (key, "source", "note") or v in (None, "") or (columns is not None and k not in columns):
                continue
            try:
                values[k] = float(v) / 100.0
            except ValueError:
                raise ReportError(f"{path}:{i}: column {k!r}: expected a percentage, got {v!r}") from None
        out.append(Reference(row[key], values, row.get("source") or ""))
    return out
