"""Success tables built from run directories (see :mod:`gdbench.protocol.store`).

Typical use::

    runs = find_runs([Path("results/runs")])
    aggregates = aggregate(load_episodes(runs))
    write_tables(aggregates, Path("results/tables"))
    print(format_suite_table_text(aggregates))

Episodes with an ``error`` count as failures in the rates and are also counted separately. If the same
(policy, suite, task, trial) appears in several runs, the most recent run's episode is used (by
``run.json`` ``created``, else the run directory's mtime) and a note says so.
"""

from __future__ import annotations

import csv
import os
from collections import defaultdict
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

from gdbench.errors import ReportError
from gdbench.protocol.results import EpisodeResult
from gdbench.protocol.store import RUN_FILE, RunStore, StoreError
from gdbench.report.stats import wilson_interval


@dataclass(frozen=True)
class Stats:
    """Success counts of a group of episodes."""

    successes: int
    trials: int
    errors: int

    @property
    def rate(self) -> float:
        """Success fraction (0.0 when there are no trials)."""
        return self.successes / self.trials if self.trials else 0.0

    @property
    def ci(self) -> tuple[float, float]:
        """Wilson 95 % interval of the success fraction."""
        return wilson_interval(self.successes, self.trials)


@dataclass(frozen=True)
class TaskRow:
    """Stats of one (policy, suite, task)."""

    policy: str
    suite: str
    task: str
    stats: Stats


@dataclass
class Aggregates:
    """Per-task and per-suite stats, with notes about how the data were combined."""

    per_task: list[TaskRow] = field(default_factory=list)
    per_suite: dict[tuple[str, str], Stats] = field(default_factory=dict)  # (policy, suite) -> pooled
    policies: list[str] = field(default_factory=list)
    suites: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def has_average(self) -> bool:
        """Tables of several suites end with an Average column."""
        return len(self.suites) > 1

    def average(self, policy: str) -> float | None:
        """Mean of the policy's per-suite rates, as the paper's Table 1 averages its four suites;
        None unless the policy has results on every suite of the table (a partial mean would not
        be comparable)."""
        stats = [self.per_suite.get((policy, s)) for s in self.suites]
        if any(st is None for st in stats):
            return None
        return sum(st.rate for st in stats if st is not None) / len(stats)


# ----------------------------------------------------------------------------- loading


@dataclass(frozen=True)
class RunEpisode:
    """One episode together with the run it came from."""

    result: EpisodeResult
    policy: str  # run.json config["policy"] (the episode's own ``policy`` if the config lacks one)
    run_id: str
    run_dir: Path
    created: float  # POSIX time of the run: run.json "created", else the directory's mtime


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


def _run_time(store: RunStore) -> float:
    """POSIX time of a run, from run.json ``created`` or else the directory's mtime."""
    if store.created:
        try:
            return datetime.fromisoformat(store.created).timestamp()
        except ValueError:
            pass
    return os.stat(store.run_dir).st_mtime


def load_episodes(run_dirs: list[Path]) -> list[RunEpisode]:
    """Read every run's episodes (read-only), tagged with the run's policy, id and time.

    A partial last line of a run (a run still being written, or killed) is skipped with a warning.
    """
    out: list[RunEpisode] = []
    for run_dir in run_dirs:
        try:
            store = RunStore.open(run_dir, repair=False)
            results = store.load()
        except StoreError as exc:
            raise ReportError(str(exc)) from exc
        config_policy = store.config.get("policy")
        created = _run_time(store)
        for result in results:
            policy = str(config_policy) if config_policy not in (None, "") else result.policy
            out.append(RunEpisode(result, policy, store.run_id, Path(run_dir), created))
    return out


# ----------------------------------------------------------------------------- aggregation


def aggregate(episodes: list[RunEpisode]) -> Aggregates:
    """Group episodes into per-(policy, suite, task) and pooled per-(policy, suite) stats.

    When a (policy, suite, task, trial) occurs in several runs the most recent run's episode wins.
    """
    chosen: dict[tuple[str, str, str, int], RunEpisode] = {}
    for ep in episodes:
        key = (ep.policy, *ep.result.key)
        prev = chosen.get(key)
        if prev is None or (ep.created, ep.run_id) > (prev.created, prev.run_id):
            chosen[key] = ep

    # Notes about overridden episodes: (policy, kept run, dropped run) -> count.
    overridden: dict[tuple[str, str, str], int] = defaultdict(int)
    for ep in episodes:
        win = chosen[(ep.policy, *ep.result.key)]
        if win is not ep and win.run_id != ep.run_id:
            overridden[(ep.policy, win.run_id, ep.run_id)] += 1
    notes = [
        f"{n} episode(s) of policy '{policy}' also appear in run {old}; used the most recent run {new}"
        for (policy, new, old), n in sorted(overridden.items())
    ]

    versions: dict[str, set[str]] = defaultdict(set)
    groups: dict[tuple[str, str, str], list[EpisodeResult]] = defaultdict(list)
    for (policy, suite, task, _trial), ep in sorted(chosen.items()):
        groups[(policy, suite, task)].append(ep.result)
        versions[suite].add(ep.result.suite_version)
    for suite, vs in sorted(versions.items()):
        if len(vs) > 1:
            notes.append(f"suite '{suite}' mixes versions {', '.join(sorted(vs))}; results are pooled")

    agg = Aggregates(notes=notes)
    pooled: dict[tuple[str, str], list[int]] = defaultdict(lambda: [0, 0, 0])
    for (policy, suite, task), results in sorted(groups.items()):
        stats = Stats(
            successes=sum(1 for r in results if r.success and r.error is None),
            trials=len(results),
            errors=sum(1 for r in results if r.error is not None),
        )
        agg.per_task.append(TaskRow(policy, suite, task, stats))
        acc = pooled[(policy, suite)]
        acc[0] += stats.successes
        acc[1] += stats.trials
        acc[2] += stats.errors
    agg.per_suite = {key: Stats(*acc) for key, acc in sorted(pooled.items())}
    agg.policies = sorted({p for p, _ in agg.per_suite})
    agg.suites = sorted({s for _, s in agg.per_suite}, key=_suite_order)
    return agg


# the paper's column order for the suites it reports; any other suite follows, alphabetically
PAPER_SUITE_ORDER = ("libero_spatial", "libero_object", "libero_goal", "libero_long")


def _suite_order(suite: str) -> tuple[int, str]:
    return (PAPER_SUITE_ORDER.index(suite) if suite in PAPER_SUITE_ORDER else len(PAPER_SUITE_ORDER), suite)


# ----------------------------------------------------------------------------- formatting


def _pct(x: float) -> str:
    return f"{100.0 * x:.1f}"


def suite_cell(stats: Stats | None) -> str:
    """Per-suite cell text such as ``98.4% (492/500)``; ``-`` when the policy has no such suite."""
    if stats is None:
        return "-"
    return f"{_pct(stats.rate)}% ({stats.successes}/{stats.trials})"


def _md_escape(text: str) -> str:
    return text.replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ")


def _md_table(header: list[str], rows: list[list[str]], right: set[int]) -> str:
    """A GitHub-flavoured Markdown table; columns in ``right`` are right-aligned."""
    align = ["---:" if i in right else "---" for i in range(len(header))]
    lines = ["| " + " | ".join(_md_escape(h) for h in header) + " |", "| " + " | ".join(align) + " |"]
    lines += ["| " + " | ".join(_md_escape(c) for c in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def _md_notes(notes: list[str]) -> str:
    return "".join(["\nNotes:\n\n", *(f"- {n}\n" for n in notes)]) if notes else ""


TASK_COLUMNS = ["policy", "suite", "task", "successes", "trials", "rate", "ci_low", "ci_high", "errors"]


def _task_rows(agg: Aggregates) -> list[list[str]]:
    rows = []
    for row in agg.per_task:
        s = row.stats
        lo, hi = s.ci
        rows.append([row.policy, row.suite, row.task, str(s.successes), str(s.trials),
                     _pct(s.rate), _pct(lo), _pct(hi), str(s.errors)])
    return rows


def _suite_csv_columns(agg: Aggregates) -> list[str]:
    cols = ["policy"]
    for suite in agg.suites:
        cols += [f"{suite}_rate", f"{suite}_successes", f"{suite}_trials"]
    return cols + (["average_rate"] if agg.has_average else [])


def _average_cell(agg: Aggregates, policy: str, suffix: str = "%") -> str:
    avg = agg.average(policy)
    return ("-" if suffix else "") if avg is None else _pct(avg) + suffix


def _suite_csv_rows(agg: Aggregates) -> list[list[str]]:
    rows = []
    for policy in agg.policies:
        row = [policy]
        for suite in agg.suites:
            s = agg.per_suite.get((policy, suite))
            row += ["", "", ""] if s is None else [_pct(s.rate), str(s.successes), str(s.trials)]
        rows.append(row + ([_average_cell(agg, policy, suffix="")] if agg.has_average else []))
    return rows


def _suite_cells(agg: Aggregates) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the per-suite table (Markdown and text)."""
    header = ["policy", *agg.suites] + (["Average"] if agg.has_average else [])
    rows = [[p, *(suite_cell(agg.per_suite.get((p, s))) for s in agg.suites)]
            + ([_average_cell(agg, p)] if agg.has_average else []) for p in agg.policies]
    return header, rows


AVERAGE_NOTE = "Average: the mean of the suite success rates (shown when a policy has results on every suite)"


def format_suite_table_text(aggregates: Aggregates) -> str:
    """Plain-text per-suite table (one row per policy, one column per suite) plus notes."""
    if not aggregates.per_suite:
        return "no episodes\n"
    header, rows = _suite_cells(aggregates)
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]

    def fmt(cells: list[str]) -> str:
        first = cells[0].ljust(widths[0])
        return "  ".join([first, *(c.rjust(w) for c, w in zip(cells[1:], widths[1:], strict=True))]).rstrip()

    lines = [fmt(header), "  ".join("-" * w for w in widths), *(fmt(r) for r in rows)]
    lines += [f"note: {n}" for n in aggregates.notes]
    return "\n".join(lines) + "\n"


def write_tables(aggregates: Aggregates, out_dir: Path) -> list[Path]:
    """Write ``per_task.{csv,md}`` and ``per_suite.{csv,md}`` into ``out_dir`` (created if needed).

    Rates and interval bounds are percentages with one decimal. Returns the paths written; raises
    :class:`ReportError` naming the directory if it cannot be created or written.
    """
    out = Path(out_dir)
    task_rows = _task_rows(aggregates)
    suite_header, suite_md_rows = _suite_cells(aggregates)
    notes = _md_notes(aggregates.notes)
    suite_notes = _md_notes([AVERAGE_NOTE, *aggregates.notes] if aggregates.has_average else aggregates.notes)
    paths = [out / "per_task.csv", out / "per_task.md", out / "per_suite.csv", out / "per_suite.md"]
    try:
        out.mkdir(parents=True, exist_ok=True)
        with open(paths[0], "w", newline="", encoding="utf-8") as f:
            writer = csv.writer(f)
            writer.writerow(TASK_COLUMNS)
            writer.writerows(task_rows)
        paths[1].write_text(_md_table(TASK_COLUMNS, task_rows, right=set(range(3, 9))) + notes,
                            encoding="utf-8")
        with open(paths[2], "w", newline="", encoding="utf-8") as f:
            writer = csv.writer(f)
            writer.writerow(_suite_csv_columns(aggregates))
            writer.writerows(_suite_csv_rows(aggregates))
        paths[3].write_text(
            _md_table(suite_header, suite_md_rows, right=set(range(1, len(suite_header)))) + suite_notes,
            encoding="utf-8",
        )
    except OSError as exc:
        raise ReportError(f"cannot write tables to {out}: {exc.strerror or exc}") from exc
    return paths
