"""Every report's layout as a :class:`gdbench.report.table.Table`, built from aggregated runs.

The paper's tables (with published numbers from ``results/reference/*.csv`` as separate rows
labelled *reported*, which never enter a measured average):

- :func:`libero_table`: one row per policy, columns Spatial / Object / Goal / Long / Average
  (Average = mean of the four suite rates, the paper's Table 1), filled from one benchmark's suites
  (:data:`gdbench.report.benchmarks.TABLE1S`): the official LIBERO suites beside the paper's rows
  (``libero``), or gdbench's procedural LIBERO-style scenes alone (``libero_procedural``).
- :func:`pro_table`: LIBERO-PRO robustness, per base suite and policy the clean rate, each
  perturbation's rate (Wilson interval) and its drop in points (``libero_pro``).
- :func:`group_table`: for a suite that declares report groups (RoboCasa-style: Pick&Place /
  Doors/Drawers / Others), one column per group pooling its tasks, and Average over all tasks
  (the paper's Table 2 averages its 24 tasks); for gdbench's procedural kitchens the paper's rows
  are a table of their own (:func:`reported_group_table`), never beside the measured ones.
- :func:`task_table`: one row per task of a suite, one column per policy.

Every measured cell keeps its :class:`Stats` and the number of trials the protocol asks for, so
cells with fewer are marked. Beside them the flat data tables (:func:`task_data_table`,
:func:`suite_table`, :func:`suite_data_table`), the ablation grid (:func:`grid_table`) and the
paired comparison (:func:`comparison_table`, :func:`comparison_summary`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from gdbench.report.ablation import ALPHA, AVERAGE, POWER, Grid, PairedTest, SeedCell, TrainedRun, data_digest
from gdbench.report.aggregate import Aggregates, Stats, pooled
from gdbench.report.benchmarks import (
    LIBERO_PRO,
    OFFICIAL_LIBERO,
    PRO_KIND_NOTE,
    PRO_KINDS,
    PRO_TABLE,
    TABLE1S,
    SuiteInfo,
    Table1,
    pro_suite,
    suite_info,
    suite_notes,
    suite_title,
    table1_suites,
)
from gdbench.report.compare import Comparison
from gdbench.report.load import Protocol, Reference, RunEpisode, demos_in, load_reference
from gdbench.report.stats import wilson_interval
from gdbench.report.table import Cell, Row, Table, mark_best, pct, points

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


def _suite_expected(protocols: dict[str, Protocol], suite: str) -> int | None:
    """The trials a suite's protocol asks for in all (None when no run records its protocol)."""
    proto = protocols.get(suite)
    return proto.trials * len(proto.tasks) if proto else None


def _first_trials(protocols: dict[str, Protocol], suites: list[str]) -> int | None:
    """The trials per task of the first of ``suites`` whose protocol is known."""
    return next((protocols[s].trials for s in suites if s in protocols), None)


def libero_table(agg: Aggregates, protocols: dict[str, Protocol], refs: list[Reference],
                 layout: Table1 = TABLE1S[0]) -> Table | None:
    """The paper's Table 1 layout filled from the suites of ``layout``'s benchmark alone (the official
    LIBERO suites by default), or None when no policy has results on one of them. ``refs`` are printed
    beside only when the benchmark is comparable with them."""
    infos = table1_suites(layout.benchmark)
    suites = [i.name for i in infos]
    policies = [p for p in agg.policies if any((p, s) in agg.per_suite for s in suites)]
    if not policies:
        return None
    rows = []
    for p in policies:
        cells = [Cell(stats=agg.per_suite.get((p, s)), expected=_suite_expected(protocols, s)) for s in suites]
        parts = [agg.per_suite.get((p, s)) for s in suites]
        if all(st is not None for st in parts):
            expected = sum(c.expected or 0 for c in cells) if all(c.expected for c in cells) else None
            cells.append(_mean_cell([st for st in parts if st is not None], expected))
        else:
            cells.append(Cell())
        rows.append(Row(p, cells))
    if layout.benchmark.comparable:
        rows += _reported_rows(refs, [*(i.reference_key for i in infos), "average"])
    table = Table(layout.name, f"{layout.benchmark.title}: success rate (%)", "Method",
                  [*(i.title for i in infos), "Average"], rows, csv_stats=True)
    table.notes += suite_notes(suites)
    table.notes.append("Average: the mean of the four suite rates (only for a policy with results on all four)")
    table.notes += agg.notes_for(policies)
    _notes(table, _first_trials(protocols, suites))
    return _bold_best_per_column(table)


def _group_rows(agg: Aggregates, suite: str, protocol: Protocol, policies: list[str]) -> list[Row]:
    """One row per policy: each group pooling its tasks, then the Average over all tasks."""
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
    return rows


def group_table(agg: Aggregates, suite: str, protocol: Protocol, refs: list[Reference]) -> Table | None:
    """The RoboCasa Table 2 layout for a suite with report groups, or None without results. Published
    rows stand beside only a suite comparable with them (see :func:`reported_group_table`)."""
    policies = [p for p in agg.policies if (p, suite) in agg.per_suite]
    if not policies or not protocol.groups:
        return None
    info = suite_info(suite)
    rows = _group_rows(agg, suite, protocol, policies)
    apart = info is not None and not info.benchmark.comparable
    rows += [] if apart else _reported_rows(refs, [*protocol.groups, "average"])
    what = suite if info is None else f"{info.benchmark.title} ({suite})"
    table = Table(f"{suite}_groups", f"{what}: success rate (%) by task group", "Method",
                  [*protocol.groups, "Average"], rows, csv_stats=True)
    table.notes += suite_notes([suite])
    if apart and refs:
        table.notes.append(f"published {info.benchmark.original} results in this layout: {suite}_groups_reported "
                           "(a table of their own, not comparable with these)")
    table.notes.append("each group pools its tasks; Average is the mean over all tasks of the suite "
                       "(shown once every task has results)")
    table.notes += agg.notes_for(policies)
    _notes(table, protocol.trials)
    return _bold_best_per_column(table)


def reported_group_table(suite: str, protocol: Protocol, refs: list[Reference]) -> Table | None:
    """The published rows of a suite's group layout in a table of their own, for a suite whose
    measured numbers are not comparable with them (gdbench's procedural kitchens); None when the
    suite is comparable (they stand in its group table) or there are none."""
    info = suite_info(suite)
    if info is None or info.benchmark.comparable or not refs or not protocol.groups:
        return None
    rows = _reported_rows(refs, [*protocol.groups, "average"])
    rows[0].section = None
    original = info.benchmark.original
    table = Table(f"{suite}_groups_reported", f"Published {original} results on {original}'s own scenes (not "
                  f"measured here): success rate (%) by task group", "Method", [*protocol.groups, "Average"], rows,
                  csv_stats=True)
    sources = ", ".join(sorted({r.source for r in refs if r.source})) or "see results/reference"
    table.notes.append(f"published numbers ({sources}), not measured here: printed for reference, not comparable "
                       f"with {suite}_groups, which is {info.benchmark.title}")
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
    info = suite_info(suite)
    what = suite if info is None else f"{suite} ({info.benchmark.title})"
    table = Table(f"tasks_{suite}", f"{what}: success rate (%) per task", "Task", policies, rows, csv_stats=True)
    table.notes += suite_notes([suite])
    table.notes += agg.notes_for(policies)
    _notes(table, expected)
    return table


def paper_tables(agg: Aggregates, protocols: dict[str, Protocol], reference_dir: Path | None) -> list[Table]:
    """The LIBERO table (official suites) and gdbench's procedural one, the LIBERO-PRO robustness
    table, a group table per suite with report groups (with its published rows apart when they are
    not comparable), and a per-task table per suite.

    ``reference_dir`` holds ``libero.csv`` and ``<suite>.csv`` of published numbers (None: none)."""

    def refs(name: str) -> list[Reference]:
        if not name or reference_dir is None or not (reference_dir / f"{name}.csv").is_file():
            return []
        return load_reference(reference_dir / f"{name}.csv")

    found = [libero_table(agg, protocols, refs(t.reference), t) for t in TABLE1S]
    found.append(pro_table(agg, protocols))
    for suite in agg.suites:
        proto = protocols.get(suite)
        if proto is not None and proto.groups:
            g = group_table(agg, suite, proto, refs(suite))
            found += [g, reported_group_table(suite, proto, refs(suite)) if g is not None else None]
    found += [task_table(agg, suite, protocols.get(suite)) for suite in agg.suites]
    return [t for t in found if t is not None]


# ----------------------------------------------------------------------------- LIBERO-PRO

PRO_NOTE = ("Clean: the official LIBERO suite; each perturbation's rate with its 95% Wilson interval and its "
            "drop (Clean minus perturbed, in percentage points; positive: worse under the perturbation); "
            "- : no results")


def _pro_row(agg: Aggregates, protocols: dict[str, Protocol], policy: str, base: SuiteInfo) -> Row | None:
    """A policy's row for one base suite: Clean, then per perturbation its rate and drop; None when the
    policy has no perturbed result on this base."""
    clean = agg.per_suite.get((policy, base.name))
    perturbed = [(pro_suite(base.base, k), agg.per_suite.get((policy, pro_suite(base.base, k)))) for k in PRO_KINDS]
    if all(st is None for _, st in perturbed):
        return None
    cells = [Cell(text=policy), Cell(stats=clean, expected=_suite_expected(protocols, base.name))]
    for suite, st in perturbed:
        cells.append(Cell(stats=st, expected=_suite_expected(protocols, suite)))
        cells.append(Cell(delta=clean.rate - st.rate) if clean is not None and clean.trials and st is not None
                     and st.trials else Cell())
    return Row(suite_title(base.name), cells)


def pro_table(agg: Aggregates, protocols: dict[str, Protocol]) -> Table | None:
    """LIBERO-PRO robustness: per base suite (Spatial, Object, Goal, Long) and policy, the clean rate and
    each perturbation's rate with its drop; None unless some policy has a LIBERO-PRO result."""
    rows: list[Row] = []
    for base in table1_suites(OFFICIAL_LIBERO):
        block = [r for p in agg.policies if (r := _pro_row(agg, protocols, p, base)) is not None]
        if block and rows:
            block[0].section = ""
        rows += block
    if not rows:
        return None
    drops = [f"{title} drop" for title in PRO_KINDS.values()]
    columns = ["Method", "Clean"]
    for title, drop in zip(PRO_KINDS.values(), drops, strict=True):
        columns += [title, drop]
    table = Table(PRO_TABLE, f"{LIBERO_PRO.title}: success rate (%) and drop (points)", "Suite",
                  columns, rows, [PRO_NOTE, PRO_KIND_NOTE], align="ll" + "r" * (len(columns) - 1),
                  csv_stats=True, csv_plain=("Method", *drops), always_ci=True)
    used = [s for s in agg.suites if (info := suite_info(s)) and info.benchmark is LIBERO_PRO]
    table.notes += agg.notes_for([r.cells[0].text for r in rows if r.cells[0].text])
    _notes(table, _first_trials(protocols, used))
    return table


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

GRID_BOLD_NOTE = ("bold (Markdown, LaTeX): significantly better than the base ({base}) in the paired test on the same "
                  "trials, after Holm's correction across the variants (two-sided alpha {alpha}); never the best mean "
                  "alone. The rows 'vs {base}' give each difference and its Holm-adjusted p")
GRID_NO_BASE_NOTE = ("no paired tests and nothing bold: the spec has no base variant (train = \"base\", or a variant "
                     "named base) to test the others against")
GRID_SEEDED_NOTE = ("each cell: the mean over training seeds of the seed's success rate (each seed the mean of its "
                    "tasks' rates; the Average the mean of the suites), its 95% hierarchical bootstrap interval (seeds "
                    "resampled, then trials within each seed and task) and (seeds x trials per seed)")
GRID_SINGLE_NOTE = ("each suite: the success rate with its 95% Wilson interval and (trials); Average: the mean of "
                    "the suite rates with a stratified bootstrap 95% interval (trials resampled within each task)")
TEST_NOTE = ("paired test: each scene (task, trial: the same frozen scene in every run) compares the variant's success "
             "fraction over its seeds with the base's; exact two-sided sign-flip test (with one seed each: exact "
             "McNemar), Holm across the variants of each row; it conditions on the trained checkpoints (the spread "
             "between training seeds is in the cells' intervals). MDE: the smallest increase over the base rate "
             "detected with power {power} at two-sided alpha {alpha} with these trials (independent-arms normal "
             "approximation: an upper bound for paired trials)")


def _seeded_text(cell: SeedCell | None) -> str:
    if cell is None:
        return "-"
    lo, hi = cell.interval
    per = cell.trials // len(cell.seeds)
    n = f"{len(cell.seeds)}x{per}" if per * len(cell.seeds) == cell.trials else f"{len(cell.seeds)} seeds, {cell.trials}"
    return f"{pct(cell.mean)} [{pct(lo)}, {pct(hi)}] ({n})"


def _single_text(stats: Stats | None) -> str:
    if stats is None or not stats.trials:
        return "-"
    lo, hi = stats.ci
    return f"{pct(stats.rate)} [{pct(lo)}, {pct(hi)}] ({stats.trials})"


def _grid_cell(g: Grid, variant: str, scope: str, text: str) -> Cell:
    """A grid cell, bold where the variant is significantly better than the base on this scope."""
    t = g.tests.get((variant, scope))
    return Cell(text=text, best=t is not None and t.better)


def _test_text(t: PairedTest | None) -> str:
    if t is None:
        return "-"
    return f"{points(t.difference)} (p={t.p_holm:.2g})"


def grid_table(g: Grid) -> Table:
    """The grid as the paper prints it: the switches as check/cross rows (and what ``--train`` trains),
    one column per variant, per suite the measured rate (with seeds: the mean over seeds with its
    hierarchical interval), their average, the paired test against the base per suite, and the
    reported average. Bold only where a variant is significantly better than the base (after Holm)."""
    spec, variants = g.spec, g.spec.variants
    rows = [Row(sw, [Cell(mark=sw in v.on) for v in variants]) for sw in spec.switches]
    if any(v.train for v in variants):
        rows.append(Row("Trained as", [Cell(text=v.train or "-") for v in variants]))
    for i, s in enumerate(spec.suites):
        cells = [_grid_cell(g, v.name, s, _seeded_text(g.cells.get((v.name, s))) if g.seeded
                            else _single_text(g.rates.get((v.name, s)))) for v in variants]
        rows.append(Row(suite_title(s), cells, section="" if i == 0 else None))
    if len(spec.suites) > 1:
        cells = []
        for v in variants:
            cell = g.cells.get((v.name, AVERAGE))
            text = _seeded_text(cell) if g.seeded or cell is None else \
                f"{pct(cell.mean)} [{pct(cell.interval[0])}, {pct(cell.interval[1])}]"
            cells.append(_grid_cell(g, v.name, AVERAGE, text))
        rows.append(Row("Average", cells))
    notes = [GRID_SEEDED_NOTE if g.seeded else GRID_SINGLE_NOTE]
    if g.base is not None:
        scopes = [*spec.suites, *([AVERAGE] if len(spec.suites) > 1 else [])]
        for i, scope in enumerate(scopes):
            title = scope if scope == AVERAGE else suite_title(scope)
            rows.append(Row(f"vs {g.base}: {title}", [Cell(text="base" if v.name == g.base else
                                                          _test_text(g.tests.get((v.name, scope)))) for v in variants],
                            section=f"Paired test against {g.base}: difference in points (Holm-adjusted p)"
                            if i == 0 else None))
        notes.append(GRID_BOLD_NOTE.format(base=g.base, alpha=ALPHA))
        notes.append(TEST_NOTE.format(power=POWER, alpha=ALPHA))
        mdes = sorted({round(100 * t.mde, 1) for (v, scope), t in g.tests.items() if t.mde is not None
                       and scope == scopes[-1]})
        if mdes:
            shown = f"{mdes[0]:.1f}" if len(mdes) == 1 else f"{mdes[0]:.1f}-{mdes[-1]:.1f}"
            notes.append(f"minimum detectable effect on {scopes[-1]}: {shown} points (see the tests table)")
    else:
        notes.append(GRID_NO_BASE_NOTE)
    notes += suite_notes(list(spec.suites))
    notes += g.notes
    flat = [(v, scope, c) for (v, scope), c in g.cells.items() if c.interval[0] == c.interval[1]]
    if flat and g.seeded:
        shown = "; ".join(f"{v} on {scope}: [{pct(lo)}, {pct(hi)}] of {c.trials} trials pooled"
                          for v, scope, c in flat for lo, hi in [wilson_interval(round(c.mean * c.trials), c.trials)])
        notes.append(f"zero-width intervals: every seed and trial had the same outcome, and the bootstrap shows no "
                     f"variation it never observed; the Wilson 95% intervals instead: {shown}")
    if g.reported and _comparable(spec.suites):
        rows.append(Row("Reported average", [Cell(reported=g.reported.get(v.name)) for v in variants]))
    elif g.reported:  # published numbers of the official benchmark never sit beside gdbench's own scenes
        notes.append("the spec's reported averages are not shown: they are published on the official benchmark, "
                     "and this grid ran on suites not comparable with it")
    return Table(f"ablation_{spec.name}", f"Ablation {spec.name}", "", [v.name for v in variants], rows,
                 notes, align="l" + "c" * len(variants))


TESTS_COLUMNS = ["variant", "pairs", "seeds", "base_seeds", "base_rate", "variant_rate", "difference", "p",
                 "p_holm", "mde", "result", "unpaired"]


def grid_tests_table(g: Grid) -> Table | None:
    """Every paired test of the grid: per scope (suite, Average) and variant the paired scenes, the seeds
    of each side, both rates on those scenes, the difference (points), p, Holm's p, the minimum
    detectable effect (points) and the outcome; None without a base or tests."""
    if not g.tests:
        return None
    scopes = [*g.spec.suites, AVERAGE]
    rows = []
    for scope in scopes:
        for v in g.spec.variants:
            t = g.tests.get((v.name, scope))
            if t is None:
                continue
            result = "better" if t.better else "worse" if t.significant else "not significant"
            cells = [v.name, str(t.pairs), str(t.seeds_variant), str(t.seeds_base), pct(t.base_rate),
                     pct(t.variant_rate), points(t.difference), f"{t.p_value:.4g}", f"{t.p_holm:.4g}",
                     "-" if t.mde is None else pct(t.mde), result, str(t.unpaired)]
            rows.append(Row(scope, [Cell(text=c) for c in cells]))
    return Table(f"ablation_{g.spec.name}_tests", f"Ablation {g.spec.name}: paired tests against {g.base}", "scope",
                 TESTS_COLUMNS, rows, [TEST_NOTE.format(power=POWER, alpha=ALPHA),
                                       ("rates and difference in percent / points on the paired scenes; mde in points "
                                       "('-': not even a variant at 100% would be detected); unpaired: scenes some "
                                       "seed of either side lacks, left out")],
                 align="ll" + "r" * (len(TESTS_COLUMNS) - 1))


GRID_DATA_COLUMNS = ["scope", "seeds", "trials", "mean", "ci_low", "ci_high", "seed_rates", "successes", "errors",
                     "base", "pairs", "difference", "p", "p_holm", "mde", "better"]


def grid_data_table(g: Grid) -> Table:
    """``grid_data``: every number of the grid, one row per variant and scope (suite, Average): the seeds
    used, trials, the mean over seeds with its interval and each seed's rate (percent), the pooled
    successes and errors (suites), and the paired test against the base (empty for the base itself)."""
    rows = []
    for v in g.spec.variants:
        for scope in [*g.spec.suites, AVERAGE]:
            cell, stats, t = g.cells.get((v.name, scope)), g.rates.get((v.name, scope)), g.tests.get((v.name, scope))
            if cell is None and stats is None:
                continue
            seeds = "" if cell is None else " ".join("-" if s is None else str(s) for s in cell.seeds)
            values = [scope, seeds, "" if cell is None else str(cell.trials), "" if cell is None else pct(cell.mean),
                      "" if cell is None else pct(cell.interval[0]), "" if cell is None else pct(cell.interval[1]),
                      "" if cell is None else " ".join(pct(r) for r in cell.seed_rates),
                      "" if stats is None else str(stats.successes), "" if stats is None else str(stats.errors),
                      g.base or ""]
            values += ["", "", "", "", "", ""] if t is None else [
                str(t.pairs), points(t.difference), f"{t.p_value:.6g}", f"{t.p_holm:.6g}",
                "" if t.mde is None else pct(t.mde), "1" if t.better else "0"]
            rows.append(Row(v.name, [Cell(text=x) for x in values]))
    return Table("grid_data", "", "variant", GRID_DATA_COLUMNS, rows)


def _short(value: Any, n: int = 12) -> str:
    if value is None:
        return "-"
    text = str(value)
    return text if value in (None, "", "unknown") or len(text) <= n else text[:n]


def _number(value: Any, fmt: str) -> str:
    return format(value, fmt) if isinstance(value, int | float) and not isinstance(value, bool) else str(value)


def _losses(final: Any) -> str:
    if not isinstance(final, dict):
        return str(final)
    return ", ".join(f"{k} {_number(v, '.4g')}" for k, v in final.items())


def _recorded_by(data: Any) -> str:
    if not isinstance(data, list):
        return "unknown"
    seen = dict.fromkeys(str(d.get("recorded_by", "unknown")) for d in data if isinstance(d, dict))
    return "; ".join(seen) or "unknown"


def _noise(data: Any) -> str:
    if not isinstance(data, list):
        return "unknown"
    return "; ".join(dict.fromkeys(_number(d.get("action_noise", "unknown"), "g") for d in data if isinstance(d, dict)))


PROVENANCE_COLUMNS = ["seed", "trained_as", "checkpoint_sha256", "code_commit", "data", "demos", "recorded_by",
                      "action_noise", "action_steps", "samples", "stage1_steps", "wall_time_s", "device", "eval_weights", "final_losses",
                      "checkpoint"]


def provenance_table(trained: list[TrainedRun]) -> Table | None:
    """One row per trained variant x seed: the checkpoint's hash, the code commit that trained it, the
    data (one digest of every demo and sidecar hash; the files in :func:`provenance_data_table`), who
    recorded the demos and with what action noise, the budget (action-loss and Stage I steps, wall
    time, device), the evaluation weights and the final losses; notes where the variants differ in
    what a fair comparison holds equal. Hashes and commits shortened to 12 characters."""
    if not trained:
        return None
    rows = []
    for t in trained:
        data = t.get("data")
        demos = demos_in(data)
        cells = ["-" if t.seed is None else str(t.seed), str(t.get("variant")), _short(t.get("checkpoint_sha256")),
                 _short(t.get("code_commit")),
                 f"{data_digest(data)} ({len(data)} files)" if isinstance(data, list) else "unknown", "unknown" if demos is None else str(demos),
                 _recorded_by(data), _noise(data), _number(t.get("action_steps"), "d"), _number(t.get("samples"), "d"),
                 _number(t.get("stage1_steps"), "d"), _number(t.get("wall_time_s"), ".1f"), str(t.get("device")),
                 str(t.get("eval_weights")), _losses(t.get("final_losses")), t.checkpoint]
        rows.append(Row(t.variant, [Cell(text=c) for c in cells]))
    notes = [("data: one digest of the demo files' sha256 (equal digests: the same demos; the sidecars' hashes are in "
              "provenance_data); "
              "wall_time_s: training wall time; final_losses: each loss term at the end of training (the mean of its "
              "last logged steps)")]
    changed = [t.label for t in trained if t.changed]
    if changed:
        notes.append(f"the checkpoint of {', '.join(changed)} has changed since it was evaluated (another hash): this "
                     f"table shows what the runs recorded, the evaluated checkpoint; its loss curve is not plotted")
    missing = [t.label for t in trained if not t.provenance]
    if missing:
        notes.append(f"no provenance recorded for {', '.join(missing)} (a run made before ablate recorded it, or "
                     f"gdbench.models.gaussiandream.provenance missing): 'unknown'")
    def compared(t: TrainedRun, key: str) -> str:
        value = t.get(key)
        if key == "data":
            return data_digest(value)
        if key == "model_config" and isinstance(value, dict):  # by definition the base has no prefix, the
            return repr(sorted((k, v) for k, v in value.items() if k not in ("use_prefix", "use_images")))  # blind no images
        return repr(value)

    native = [t for t in trained if t.provenance and not str(t.get("variant")).startswith("lerobot:")]
    for key, what, among in (("action_steps", "action-loss steps (unequal budgets)", trained),
                             ("samples", "samples seen (steps x batch: unequal budgets)", trained),
                             ("data", "training demos", trained), ("code_commit", "code commits", trained),
                             ("device", "devices", trained),
                             # a LeRobot policy has its own model and weights by definition: compared among
                             # the native variants only
                             ("eval_weights", "evaluation weights", native), ("model_config", "model sizes", native)):
        values = {compared(t, key) for t in among if t.provenance}
        if len(values) > 1:
            notes.append(f"the variants differ in {what}: compare them with care")
    return Table("provenance", "Provenance of the trained checkpoints", "variant", PROVENANCE_COLUMNS, rows, notes,
                 align="l" * (len(PROVENANCE_COLUMNS) + 1))


def provenance_data_table(trained: list[TrainedRun]) -> Table | None:
    """The demo files each trained variant x seed read: file, sha256, demos, sidecars' sha256, who
    recorded it and with what action noise (hashes shortened to 12 characters)."""
    rows = []
    for t in trained:
        data = t.get("data")
        for d in data if isinstance(data, list) else []:
            if isinstance(d, dict):
                cells = ["-" if t.seed is None else str(t.seed), str(d.get("file", "unknown")),
                         _short(d.get("sha256", "unknown")), str(d.get("demos", "unknown")),
                         _short(d.get("sidecars_sha256", "unknown")), str(d.get("recorded_by", "unknown")),
                         _number(d.get("action_noise", "unknown"), "g")]
                rows.append(Row(t.variant, [Cell(text=c) for c in cells]))
    if not rows:
        return None
    return Table("provenance_data", "Training data of the trained checkpoints", "variant",
                 ["seed", "file", "sha256", "demos", "sidecars_sha256", "recorded_by", "action_noise"], rows,
                 align="l" * 8)


def _comparable(suites: tuple[str, ...] | list[str]) -> bool:
    """Whether every suite is one whose published numbers may be printed beside measured ones."""
    infos = [suite_info(s) for s in suites]
    return bool(infos) and all(i is not None and i.benchmark.comparable for i in infos)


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




# ----------------------------------------------------------------------------- policy timing


def timing_table(episodes: list[RunEpisode]) -> Table | None:
    """Where a policy's time goes, per row label and suite: the runner's round trip per query, the
    model time the policy server reported for it (``server_timing.infer_ms``), and the difference
    (network, encoding, the client's own work). None when no episode queried a policy."""
    groups: dict[tuple[str, str], list[RunEpisode]] = {}
    for e in episodes:
        if e.result.policy_calls:
            groups.setdefault((e.policy, e.result.suite), []).append(e)
    if not groups:
        return None
    rows = []
    for (policy, suite), eps in sorted(groups.items()):
        calls = sum(e.result.policy_calls for e in eps)
        wall = sum(e.result.policy_time_s for e in eps)
        served = [e.result for e in eps if e.result.policy_server_time_s is not None and e.result.policy_server_calls]
        s_calls = sum(r.policy_server_calls for r in served)
        round_trip = 1000 * wall / calls
        cells = [str(len(eps)), str(calls), f"{round_trip:.1f}", "", ""]
        if s_calls:
            model = 1000 * sum(r.policy_server_time_s or 0.0 for r in served) / s_calls
            cells[3] = f"{model:.1f}"
            if s_calls == calls:  # every query reported its time: the rest is network and encoding
                cells[4] = f"{round_trip - model:.1f}"
        rows.append(Row(f"{policy} / {suite}", [Cell(text=c) for c in cells + [str(s_calls)]]))
    notes = ["round trip: the runner's time per query (a remote policy's whole request, resets included)",
             "model: the server's own time per query as it reported it (server_timing.infer_ms)",
             "network and encoding: round trip minus model, shown when every query reported its time"]
    return Table("timing", "Policy time per query (ms)", "policy / suite",
                 ["episodes", "queries", "round_trip_ms", "model_ms", "network_and_encoding_ms",
                  "queries_with_model_time"], rows, notes=notes)
