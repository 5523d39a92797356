"""Every report's layout as a :class:`gdbench.report.table.Table`, built from aggregated runs.

The paper's tables (with published numbers from ``results/reference/*.csv`` as separate rows
labelled *reported*, which never enter a measured average):

- :func:`libero_table`: one row per policy, columns Spatial / Object / Goal / Long / Average
  (Average = mean of the four suite rates, the paper's Table 1).
- :func:`group_table`: for a suite that declares report groups (RoboCasa-style: Pick&Place /
  Doors/Drawers / Others), one column per group pooling its tasks, and Average over all tasks
  (the paper's Table 2 averages its 24 tasks).
- :func:`task_table`: one row per task of a suite, one column per policy.

Every measured cell keeps its :class:`Stats` and the number of trials the protocol asks for, so
cells with fewer are marked. Beside them the flat data tables (:func:`task_data_table`,
:func:`suite_table`, :func:`suite_data_table`), the ablation grid (:func:`grid_table`) and the
paired comparison (:func:`comparison_table`, :func:`comparison_summary`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from gdbench.report.ablation import Grid
from gdbench.report.aggregate import LIBERO_SUITES, LIBERO_TITLES, Aggregates, Stats, pooled
from gdbench.report.compare import Comparison
from gdbench.report.load import Protocol, Reference, load_reference
from gdbench.report.table import Cell, Row, Table, mark_best, pct

# ----------------------------------------------------------------------------- notes and helpers

REPORTED_NOTE = ("rows marked (reported) are published numbers ({sources}), printed for comparison; "
                 "they are not measured here and enter no measured average")
SHORT_NOTE = "† fewer trials than the protocol asks for ({trials} per task): not comparable to the paper"
AVERAGE_NOTE = "Average: the mean of the suite success rates (shown when a policy has results on every suite)"


def _notes(table: Table, protocol_trials: int | None) -> None:
    sources = sorted({r.source for r in table.rows if r.reported and r.source})
    if any(r.reported for r in table.rows):
        table.notes.append(REPORTED_NOTE.format(sources=", ".join(sources) or "see results/reference"))
    if any(c.short for r in table.rows for c in r.cells):
        table.notes.append(SHORT_NOTE.format(trials=protocol_trials or "?"))


def _reported_rows(refs: list[Reference], keys: list[str]) -> list[Row]:
    rows = [Row(f"{r.method} (reported)", [Cell(reported=r.values.get(k)) for k in keys], True, r.source)
            for r in refs]
    if rows:
        rows[0].section = "Reported"
    return rows


def _bold_best_per_column(table: Table) -> Table:
    """Mark the best value of each column (over measured and reported rows; a cell with fewer trials
    than the protocol asks for is not comparable and never sets the best)."""
    for col in range(len(table.columns)):
        cells = [r.cells[col] for r in table.rows]
        for row, best in zip(table.rows, mark_best([c.value for c in cells], [not c.short for c in cells]),
                             strict=True):
            row.cells[col] = dataclasses.replace(row.cells[col], best=best)
    return table


def _mean_cell(parts: list[Stats], expected: int | None) -> Cell:
    """The mean of per-part rates; pooled (with its interval) when every part has the same trials."""
    if len({s.trials for s in parts}) == 1:
        return Cell(stats=pooled(parts), expected=expected)
    return Cell(mean=sum(s.rate for s in parts) / len(parts))


# ----------------------------------------------------------------------------- the paper's tables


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
                  rows + _reported_rows(refs, keys), csv_stats=True)
    table.notes.append("Average: the mean of the four suite rates (only for a policy with results on all four)")
    _notes(table, next((p.trials for p in protocols.values()), None))
    return _bold_best_per_column(table)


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
                cells.append(Cell(stats=pooled(parts) if parts else None, expected=protocol.trials * len(tasks)))
            else:
                cells.append(_mean_cell(parts, protocol.trials * len(tasks)))
        complete = len(all_parts) == len(protocol.tasks)
        cells.append(_mean_cell(all_parts, protocol.trials * len(protocol.tasks)) if complete else Cell())
        rows.append(Row(p, cells))
    table = Table(f"{suite}_groups", f"{suite} success rate (%) by task group", "Method",
                  [*protocol.groups, "Average"], rows + _reported_rows(refs, [*protocol.groups, "average"]),
                  csv_stats=True)
    table.notes.append("each group pools its tasks; Average is the mean over all tasks of the suite "
                       "(shown once every task has results)")
    _notes(table, protocol.trials)
    return _bold_best_per_column(table)


def task_table(agg: Aggregates, suite: str, protocol: Protocol | None) -> Table | None:
    """Per-task success of every policy on ``suite`` (no best: the columns are policies)."""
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
    table = Table(f"tasks_{suite}", f"{suite}: success rate (%) per task", "Task", policies, rows, csv_stats=True)
    _notes(table, expected)
    return table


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


# ----------------------------------------------------------------------------- flat data tables


def task_data_table(agg: Aggregates) -> Table:
    """``per_task``: one row per (policy, suite, task) with counts, rate and interval (percent)."""
    rows = []
    for r in agg.per_task:
        s = r.stats
        lo, hi = s.ci
        rows.append(Row(r.policy, [Cell(text=x) for x in (r.suite, r.task, str(s.successes), str(s.trials),
                                                          pct(s.rate), pct(lo), pct(hi), str(s.errors))]))
    return Table("per_task", "", "policy", ["suite", "task", "successes", "trials", "rate", "ci_low", "ci_high",
                                            "errors"], rows, list(agg.notes), align="lll" + "r" * 6,
                 notes_heading="Notes:")


def _average(agg: Aggregates, policy: str, suffix: str) -> Cell:
    avg = agg.average(policy)
    return Cell(text=("-" if suffix else "") if avg is None else pct(avg) + suffix)


def suite_table(agg: Aggregates) -> Table:
    """``per_suite``: one row per policy, one column per suite (``98.4% (492/500)``), and Average."""
    def cell(stats: Stats | None) -> Cell:
        return Cell(text="-" if stats is None else f"{pct(stats.rate)}% ({stats.successes}/{stats.trials})")

    rows = [Row(p, [*(cell(agg.per_suite.get((p, s))) for s in agg.suites)]
                + ([_average(agg, p, "%")] if agg.has_average else [])) for p in agg.policies]
    notes = [AVERAGE_NOTE, *agg.notes] if agg.has_average else list(agg.notes)
    return Table("per_suite", "", "policy", [*agg.suites] + (["Average"] if agg.has_average else []), rows, notes,
                 notes_heading="Notes:")


def suite_data_table(agg: Aggregates) -> Table:
    """``per_suite`` as data: rate, successes and trials of each suite, and the average rate."""
    columns = [f"{s}_{x}" for s in agg.suites for x in ("rate", "successes", "trials")]
    rows = []
    for p in agg.policies:
        cells = []
        for s in agg.suites:
            st = agg.per_suite.get((p, s))
            cells += [Cell(text=x) for x in (("", "", "") if st is None else
                                             (pct(st.rate), str(st.successes), str(st.trials)))]
        rows.append(Row(p, cells + ([_average(agg, p, "")] if agg.has_average else [])))
    return Table("per_suite", "", "policy", columns + (["average_rate"] if agg.has_average else []), rows)


# ----------------------------------------------------------------------------- ablation grid


def grid_table(g: Grid) -> Table:
    """The grid as the paper prints it: the switches as check/cross rows, one column per variant,
    the measured rate per suite, their average (best in bold) and the reported average."""
    spec, variants = g.spec, g.spec.variants
    rows = [Row(sw, [Cell(mark=sw in v.on) for v in variants]) for sw in spec.switches]
    for i, s in enumerate(spec.suites):
        title = f"LIBERO-{LIBERO_TITLES[s]}" if s in LIBERO_TITLES else s
        rows.append(Row(title, [Cell(stats=g.rates.get((v.name, s))) for v in variants],
                        section="" if i == 0 else None))
    if len(spec.suites) > 1:
        avgs = [g.average(v.name) for v in variants]
        best = mark_best(avgs, [True] * len(avgs))
        rows.append(Row("Average", [Cell(mean=a, best=b) for a, b in zip(avgs, best, strict=True)]))
    if g.reported:
        rows.append(Row("Reported average", [Cell(reported=g.reported.get(v.name)) for v in variants]))
    return Table(f"ablation_{spec.name}", f"Ablation {spec.name}", "", [v.name for v in variants], rows,
                 align="l" + "c" * len(variants))


# ----------------------------------------------------------------------------- paired comparison

COMPARISON_COLUMNS = ["task", "trials", "rate_a", "rate_b", "difference", "ci_low", "ci_high", "only_a",
                      "only_b", "mcnemar_p"]
COMPARISON_NOTE = ("difference B-A in percentage points with Newcombe's paired 95% interval; exact two-sided "
                   "McNemar test on the discordant trials")


def _signed(x: float) -> str:
    return f"{100 * x:+.1f}"


def _comparison_rows(c: Comparison, interval: bool) -> list[Row]:
    rows = []
    for suite, task, p in [*c.per_task, ("all", "all", c.overall)]:
        lo, hi = p.ci
        ci = [f"[{_signed(lo)}, {_signed(hi)}]"] if interval else [_signed(lo), _signed(hi)]
        cells = [task, str(p.n), pct(p.rate_a), pct(p.rate_b), _signed(p.difference), *ci, str(p.only_a),
                 str(p.only_b), f"{p.p_value:.4g}"]
        rows.append(Row(suite, [Cell(text=x) for x in cells]))
    return rows


def comparison_table(c: Comparison) -> Table:
    """Per task and overall: both rates, B - A with its paired interval, discordant counts, McNemar p."""
    return Table("compare", "", "suite", COMPARISON_COLUMNS, _comparison_rows(c, interval=False),
                 align="ll" + "r" * (len(COMPARISON_COLUMNS) - 1), legend=[("A", c.run_a), ("B", c.run_b)])


def comparison_summary(c: Comparison) -> Table:
    """:func:`comparison_table` for a terminal: short headers, the interval in one column, a note."""
    columns = ["task", "n", "A %", "B %", "B-A", "95% CI", "only A", "only B", "McNemar p"]
    return Table("compare", "", "suite", columns, _comparison_rows(c, interval=True),
                 [COMPARISON_NOTE], align="ll" + "r" * (len(columns) - 1), legend=[("A", c.run_a), ("B", c.run_b)])


