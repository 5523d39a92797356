"""The paper's table layouts, built from aggregated runs and the published reference numbers.

- :func:`libero_table`: one row per policy, columns Spatial / Object / Goal / Long / Average
  (Average = mean of the four suite rates, the paper's Table 1).
- :func:`group_table`: for a suite that declares report groups (RoboCasa-style: Pick&Place /
  Doors/Drawers / Others), one column per group pooling its tasks, and Average over all tasks
  (the paper's Table 2 averages its 24 tasks).
- :func:`task_table`: one row per task of a suite, one column per policy.

Every measured cell keeps its :class:`Stats` (rate, trials, Wilson interval) and the number of
trials the protocol asks for, so cells with fewer are marked. Published numbers come from
``results/reference/*.csv`` as separate rows labelled *reported*; they never enter a measured
average.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

from gdbench.report.tables import Aggregates, ReportError, Stats

LIBERO_SUITES = ("libero_spatial", "libero_object", "libero_goal", "libero_long")
LIBERO_TITLES = {"libero_spatial": "Spatial", "libero_object": "Object", "libero_goal": "Goal",
                 "libero_long": "Long"}


@dataclass(frozen=True)
class Cell:
    """One table cell: measured (``stats``), a derived mean (``mean``) or a reported number."""

    stats: Stats | None = None
    mean: float | None = None  # a mean of rates where pooling would differ (shown without interval)
    reported: float | None = None  # a published rate (fraction)
    expected: int | None = None  # trials the protocol asks for

    @property
    def value(self) -> float | None:
        if self.reported is not None:
            return self.reported
        if self.mean is not None:
            return self.mean
        return self.stats.rate if self.stats is not None and self.stats.trials else None

    @property
    def short(self) -> bool:
        """Fewer trials than the protocol asks for."""
        return self.stats is not None and self.expected is not None and self.stats.trials < self.expected


@dataclass
class Row:
    label: str
    cells: list[Cell]
    reported: bool = False
    source: str = ""


@dataclass
class Table:
    name: str  # file stem
    title: str
    corner: str  # header of the label column
    columns: list[str]
    rows: list[Row]
    notes: list[str] = field(default_factory=list)
    bold_best: bool = True  # bold the best value of each column (not in per-task tables: columns are policies)

    @property
    def measured(self) -> list[Row]:
        return [r for r in self.rows if not r.reported]

    def best(self, col: int) -> float | None:
        """The best value of a column (over measured and reported rows; a cell with fewer trials
        than the protocol asks for is not comparable and never the best)."""
        values = [r.cells[col].value for r in self.rows if r.cells[col].value is not None and not r.cells[col].short]
        return max(values) if values else None  # type: ignore[type-var]


@dataclass(frozen=True)
class Protocol:
    """What the protocol asks of a suite: trials per task, its tasks and their groups."""

    trials: int
    tasks: tuple[str, ...]
    groups: tuple[str, ...] = ()
    task_groups: dict[str, str] = field(default_factory=dict)


# ----------------------------------------------------------------------------- reference numbers


@dataclass(frozen=True)
class Reference:
    method: str
    values: dict[str, float]  # column key -> rate (fraction)
    source: str


def load_reference(path: Path) -> list[Reference]:
    """Read a reference CSV: a ``method`` column, one column per table column (percent), an
    optional ``average`` and ``source``."""
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
    except OSError as exc:
        raise ReportError(f"cannot read reference numbers {path}: {exc.strerror or exc}") from exc
    out = []
    for i, row in enumerate(rows, start=2):
        if not row.get("method"):
            raise ReportError(f"{path}:{i}: missing 'method'")
        values = {}
        for k, v in row.items():
            if k in ("method", "source", "note") or v in (None, ""):
                continue
            try:
                values[k] = float(v) / 100.0
            except ValueError:
                raise ReportError(f"{path}:{i}: column {k!r}: expected a percentage, got {v!r}") from None
        out.append(Reference(row["method"], values, row.get("source") or ""))
    return out


def _reported_rows(refs: list[Reference], keys: list[str]) -> list[Row]:
    return [Row(f"{r.method} (reported)", [Cell(reported=r.values.get(k)) for k in keys], True, r.source)
            for r in refs]


REPORTED_NOTE = ("rows marked (reported) are published numbers ({sources}), printed for comparison; "
                 "they are not measured here and enter no measured average")
SHORT_NOTE = "† fewer trials than the protocol asks for ({trials} per task): not comparable to the paper"


def _notes(table: Table, protocol_trials: int | None) -> None:
    sources = sorted({r.source for r in table.rows if r.reported and r.source})
    if any(r.reported for r in table.rows):
        table.notes.append(REPORTED_NOTE.format(sources=", ".join(sources) or "see results/reference"))
    if any(c.short for r in table.rows for c in r.cells):
        table.notes.append(SHORT_NOTE.format(trials=protocol_trials or "?"))


# ----------------------------------------------------------------------------- builders


def _pooled(stats: list[Stats]) -> Stats:
    return Stats(sum(s.successes for s in stats), sum(s.trials for s in stats), sum(s.errors for s in stats))


def _mean_cell(parts: list[Stats], expected: int | None) -> Cell:
    """The mean of per-part rates; pooled (with its interval) when every part has the same trials."""
    if len({s.trials for s in parts}) == 1:
        return Cell(stats=_pooled(parts), expected=expected)
    return Cell(mean=sum(s.rate for s in parts) / len(parts))


def libero_table(agg: Aggregates, protocols: dict[str, Protocol], refs: list[Reference]) -> Table | None:
    """The paper's Table 1 layout, or None when no policy has results on a LIBERO suite."""
    policies = [p for p in agg.policies if any((p, s) in agg.per_suite for s in LIBERO_SUITES)]
    if not policies:
        return None
    rows = []
    for p in policies:
        cells = []
        for s in LIBERO_SUITES:
            proto = protocols.get(s)
            expected = proto.trials * len(proto.tasks) if proto else None
            cells.append(Cell(stats=agg.per_suite.get((p, s)), expected=expected))
        parts = [agg.per_suite.get((p, s)) for s in LIBERO_SUITES]
        if all(st is not None for st in parts):
            expected = sum(c.expected or 0 for c in cells) if all(c.expected for c in cells) else None
            cells.append(_mean_cell([st for st in parts if st is not None], expected))
        else:
            cells.append(Cell())
        rows.append(Row(p, cells))
    keys = [*LIBERO_SUITES, "average"]
    table = Table("libero", "LIBERO success rate (%)", "Method", [*LIBERO_TITLES.values(), "Average"],
                  rows + _reported_rows(refs, keys))
    table.notes.append("Average: the mean of the four suite rates (only for a policy with results on all four)")
    _notes(table, next((p.trials for p in protocols.values()), None))
    return table


def group_table(agg: Aggregates, suite: str, protocol: Protocol, refs: list[Reference]) -> Table | None:
    """The RoboCasa Table 2 layout for a suite with report groups, or None without results."""
    policies = [p for p in agg.policies if (p, suite) in agg.per_suite]
    if not policies or not protocol.groups:
        return None
    by_task = {(r.policy, r.task): r.stats for r in agg.per_task if r.suite == suite}
    rows = []
    for p in policies:
        cells = []
        all_parts: list[Stats] = []
        for g in protocol.groups:
            tasks = [t for t in protocol.tasks if protocol.task_groups.get(t) == g]
            parts = [by_task[(p, t)] for t in tasks if (p, t) in by_task]
            all_parts += parts
            if len(parts) < len(tasks) or not parts:
                cells.append(Cell(stats=_pooled(parts) if parts else None, expected=protocol.trials * len(tasks)))
            else:
                cell = _mean_cell(parts, protocol.trials * len(tasks))
                cells.append(cell)
        complete = len(all_parts) == len(protocol.tasks)
        cells.append(_mean_cell(all_parts, protocol.trials * len(protocol.tasks)) if complete else Cell())
        rows.append(Row(p, cells))
    table = Table(f"{suite}_groups", f"{suite} success rate (%) by task group", "Method",
                  [*protocol.groups, "Average"], rows + _reported_rows(refs, [*protocol.groups, "average"]))
    table.notes.append("each group pools its tasks; Average is the mean over all tasks of the suite "
                       "(shown once every task has results)")
    _notes(table, protocol.trials)
    return table


def task_table(agg: Aggregates, suite: str, protocol: Protocol | None) -> Table | None:
    """Per-task success of every policy on ``suite``."""
    rows_by_task: dict[str, dict[str, Stats]] = {}
    for r in agg.per_task:
        if r.suite == suite:
            rows_by_task.setdefault(r.task, {})[r.policy] = r.stats
    if not rows_by_task:
        return None
    policies = [p for p in agg.policies if any(p in d for d in rows_by_task.values())]
    order = list(protocol.tasks) if protocol else []
    tasks = [t for t in order if t in rows_by_task] + sorted(t for t in rows_by_task if t not in order)
    expected = protocol.trials if protocol else None
    rows = [Row(t, [Cell(stats=rows_by_task[t].get(p), expected=expected) for p in policies]) for t in tasks]
    table = Table(f"tasks_{suite}", f"{suite}: success rate (%) per task", "Task", policies, rows, bold_best=False)
    _notes(table, expected)
    return table


# ----------------------------------------------------------------------------- putting it together


def load_protocols(run_dirs: list[Path], suites: list[str]) -> dict[str, Protocol]:
    """Each suite's protocol: from the runs' ``run.json`` (``config.protocol``), else its suite file."""
    import json

    from gdbench.errors import GdbenchError
    from gdbench.families import load_suite

    out: dict[str, Protocol] = {}
    for run_dir in run_dirs:
        try:
            cfg = json.loads((Path(run_dir) / "run.json").read_text(encoding="utf-8")).get("config", {})
        except (OSError, ValueError):
            continue
        p = cfg.get("protocol")
        if isinstance(p, dict) and cfg.get("suite") and cfg["suite"] not in out:
            out[cfg["suite"]] = Protocol(int(p["trials"]), tuple(p["tasks"]), tuple(p.get("groups", ())),
                                         dict(p.get("task_groups", {})))
    for s in suites:
        if s not in out:
            try:
                spec = load_suite(s)
            except GdbenchError:
                continue
            out[s] = Protocol(spec.trials, tuple(spec.task_names), spec.groups,
                              {t.name: t.group for t in spec.tasks})
    return out


def paper_tables(agg: Aggregates, protocols: dict[str, Protocol], reference_dir: Path | None) -> list[Table]:
    """The LIBERO table, a group table per suite with report groups, and a per-task table per suite.

    ``reference_dir`` holds ``libero.csv`` and ``<suite>.csv`` of published numbers (None: none)."""

    def refs(name: str) -> list[Reference]:
        if reference_dir is None or not (reference_dir / f"{name}.csv").is_file():
            return []
        return load_reference(reference_dir / f"{name}.csv")

    tables: list[Table] = []
    lib = libero_table(agg, protocols, refs("libero"))
    if lib is not None:
        tables.append(lib)
    for suite in agg.suites:
        proto = protocols.get(suite)
        if proto is not None and proto.groups:
            g = group_table(agg, suite, proto, refs(suite))
            if g is not None:
                tables.append(g)
    for suite in agg.suites:
        t = task_table(agg, suite, protocols.get(suite))
        if t is not None:
            tables.append(t)
    return tables
