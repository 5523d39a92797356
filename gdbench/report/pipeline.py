"""The report commands end to end: load -> aggregate -> layout -> render -> files.

Each function returns a :class:`Report`: the text to print and the files it wrote. The CLI
(``gdbench report tables|plots|compare``, the grid of ``gdbench ablate``) only prints them.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gdbench.errors import ReportError, count
from gdbench.report.ablation import AblationSpec, TrainedRun, grid
from gdbench.report.aggregate import Aggregates, aggregate
from gdbench.report.benchmarks import PRO_TABLE, TABLE1S
from gdbench.report.compare import compare_runs
from gdbench.report.layouts import (
    comparison_summary,
    comparison_table,
    grid_data_table,
    grid_table,
    grid_tests_table,
    paper_tables,
    provenance_data_table,
    provenance_table,
    suite_data_table,
    suite_table,
    task_data_table,
    timing_table,
)
from gdbench.report.load import Run, episodes_of, find_runs, load_runs, protocols_of, resolve_run
from gdbench.report.render import table_files, to_csv, to_latex, to_markdown, to_text, write_files


@dataclass
class Report:
    """What a report command prints and the files it wrote."""

    text: str
    written: list[Path] = field(default_factory=list)

    @property
    def output(self) -> str:
        """The text, then a ``wrote <path>`` line per file."""
        return self.text + "".join(f"wrote {p}\n" for p in self.written)


def suite_summary(agg: Aggregates) -> str:
    """The per-suite table as text (one row per policy, one column per suite) with its notes."""
    return to_text(suite_table(agg)) if agg.per_suite else "no episodes\n"


def data_files(agg: Aggregates) -> dict[str, str]:
    """``per_task.{csv,md}`` and ``per_suite.{csv,md}``: every count, rate and interval (percent)."""
    task = task_data_table(agg)
    return {"per_task.csv": to_csv(task), "per_task.md": to_markdown(task),
            "per_suite.csv": to_csv(suite_data_table(agg)), "per_suite.md": to_markdown(suite_table(agg))}


def stale_files(out_dir: Path, written: list[Path]) -> list[Path]:
    """Benchmark tables (``libero``, ``libero_procedural``, ``libero_pro``) in ``out_dir`` that this report
    did not write: left by an earlier one (perhaps one that put procedural numbers in ``libero.*``)."""
    stems = {t.name for t in TABLE1S} | {PRO_TABLE}
    done = {p.name for p in written}
    return sorted(p for p in Path(out_dir).glob("*.*") if p.stem in stems and p.name not in done)


def clean_runs(runs: list[Run]) -> tuple[list[Run], str]:
    """The runs without perturbations, and a note naming the perturbed ones left out: success tables
    and plots show clean episodes only (a perturbed run of the same label would otherwise replace the
    clean episodes of its trials); ``gdbench report robustness`` pairs the perturbed ones."""
    clean = [r for r in runs if not r.info.perturbations]
    left = [r for r in runs if r.info.perturbations]
    if not left:
        return clean, ""
    shown = ", ".join(f"{r.info.run_id} ({' + '.join(r.info.perturbations)})" for r in left[:5])
    more = f" and {len(left) - 5} more" if len(left) > 5 else ""
    return clean, (f"note: {count(len(left), 'perturbed run')} left out of these tables ({shown}{more}); "
                   f"`gdbench report robustness` compares them with the clean runs\n")


def tables_report(paths: list[Path], out_dir: Path, formats: tuple[str, ...], ci: bool,
                  reference_dir: Path | None) -> Report:
    """``per_task`` and ``per_suite`` data (CSV, Markdown) and the paper's tables in ``formats``;
    prints the paper's tables (else the per-suite table) and names benchmark tables in ``out_dir``
    left by an earlier report. Perturbed runs are left out (:func:`clean_runs`)."""
    runs, left_out = clean_runs(load_runs(find_runs(paths)))
    episodes = episodes_of(runs)
    agg = aggregate(episodes)
    tables = paper_tables(agg, protocols_of(runs), reference_dir)
    timing = timing_table(episodes)
    files = data_files(agg) | table_files(tables, formats, ci)
    if timing is not None:
        files |= {"timing.csv": to_csv(timing), "timing.md": to_markdown(timing)}
    written = write_files(out_dir, files)
    shown = [t for t in tables if not t.name.startswith("tasks_")]
    text = "\n".join(to_text(t, ci) for t in shown) + "\n" if shown else suite_summary(agg) + "\n"
    if timing is not None and any(e.result.policy_server_calls for e in episodes):  # a server reported model time
        text += "\n" + to_text(timing)
    text += "".join(f"note: {p} is from an earlier report, not these runs (not rewritten; delete it)\n"
                    for p in stale_files(out_dir, written))
    return Report(text + left_out + unverifiable_note(runs), written)


def unverifiable_note(runs: list[Run]) -> str:
    """A note naming the runs of served policies whose server said nothing of what it serves: a restart
    with another checkpoint behind the address could not have been noticed, so their rows are unverifiable."""
    odd = [r.info.run_id for r in runs if r.info.unverifiable]
    if not odd:
        return ""
    more = f" and {len(odd) - 5} more" if len(odd) > 5 else ""
    return (f"note: {count(len(odd), 'run')} of a served policy whose server gave no identity "
            f"({', '.join(odd[:5])}{more}): nothing shows that one checkpoint served all of its episodes\n")


def plots_report(paths: list[Path], out_dir: Path, suites: list[str]) -> Report:
    """Success bars of ``suites`` (default: every suite in the runs): per task, per report group for a
    suite that declares groups, and per suite."""
    from gdbench.report.plots import plot_all  # matplotlib only when plotting

    runs, left_out = clean_runs(load_runs(find_runs(paths)))
    agg = aggregate(episodes_of(runs))
    bad = [s for s in suites if s not in agg.suites]
    if bad:
        raise ReportError(f"no episodes of {bad} in these runs; suites there: {', '.join(agg.suites)}")
    return Report(left_out, plot_all(agg, out_dir, suites or None, protocols_of(runs)))


def compare_report(run_a: str, run_b: str, runs_root: Path, out_dir: Path | None,
                   sequential: dict[str, Any] | None = None) -> Report:
    """The paired comparison of two runs (directories, or run ids under ``runs_root``); with
    ``out_dir`` also ``compare.csv`` and ``compare.md``. With ``sequential`` (``alpha``, ``beta``,
    ``effect``, ``max_pairs``) also when the sequential test would have stopped
    (:mod:`gdbench.report.sequential`; with ``out_dir`` its outcome in ``sequential.json``)."""
    dir_a, dir_b = resolve_run(run_a, runs_root), resolve_run(run_b, runs_root)
    c = compare_runs(dir_a, dir_b)
    table = comparison_table(c)
    files = {"compare.csv": to_csv(table), "compare.md": to_markdown(table)}
    text = to_text(comparison_summary(c))
    if sequential is not None:
        from gdbench.report.sequential import replay_runs, summary_lines

        result = replay_runs(dir_a, dir_b, **sequential)
        text += "\n" + "".join(line + "\n" for line in summary_lines(result))
        files["sequential.json"] = json.dumps(result.to_json(), indent=2) + "\n"
    written = write_files(out_dir, files) if out_dir is not None else []
    return Report(text, written)


def ablation_report(spec: AblationSpec, run_dirs: list[Path], out_dir: Path, reference_dir: Path | None,
                    provenance: dict[str, dict[str, Any]] | None = None, plot: bool = True) -> Report:
    """The grid of an ablation from its runs, printed with its paired tests and the provenance of its
    trained checkpoints, and written into ``out_dir``: ``grid.{csv,md,tex}``, ``grid_data.csv`` (every
    number), ``grid_tests.{csv,md,tex}`` (with a base variant), and for natively trained variants
    ``provenance.{csv,md,json}``, ``provenance_data.{csv,md}``, ``losses.csv`` and ``losses.{png,pdf}``
    (with ``plot``). ``provenance``: per checkpoint path, what the caller read from the checkpoint, for
    runs whose ``run.json`` does not record it."""
    from gdbench.report.ablation import run_metas, trained_runs

    g = grid(spec, episodes_of(load_runs(run_dirs)), reference_dir)
    table, tests = grid_table(g), grid_tests_table(g)
    files = {"grid.csv": to_csv(table), "grid.md": to_markdown(table), "grid.tex": to_latex(table),
             "grid_data.csv": to_csv(grid_data_table(g))}
    text = to_text(table)
    if tests is not None:
        files |= {"grid_tests.csv": to_csv(tests), "grid_tests.md": to_markdown(tests), "grid_tests.tex": to_latex(tests)}
        text += "\n" + to_text(tests)
    trained = trained_runs(spec, run_metas(run_dirs), provenance)
    prov, data = provenance_table(trained), provenance_data_table(trained)
    if prov is not None:
        files |= {"provenance.csv": to_csv(prov), "provenance.md": to_markdown(prov),
                  "provenance.json": json.dumps(provenance_json(trained), indent=1, default=str) + "\n",
                  "losses.csv": losses_csv(trained)}
        text += "\n" + to_text(prov)
    if data is not None:
        files |= {"provenance_data.csv": to_csv(data), "provenance_data.md": to_markdown(data)}
    written = write_files(out_dir, files)
    if plot and any(isinstance(t.get("history"), list) and t.get("history") for t in trained):
        from gdbench.report.ablation_plot import plot_losses  # matplotlib only when plotting

        written += plot_losses(trained, out_dir)
    return Report(text, written)


def provenance_json(trained: list[TrainedRun]) -> list[dict[str, Any]]:
    """Each trained variant x seed's provenance without its loss history (``losses.csv`` holds that)."""
    return [{"variant": t.variant, "seed": t.seed, "checkpoint": t.checkpoint,
             **{k: v for k, v in t.provenance.items() if k not in ("history", "variant")},
             "trained_as": t.get("variant")} for t in trained]


LOSS_COLUMNS = ("step", "loss", "action", "gd", "lr")


def losses_csv(trained: list[TrainedRun]) -> str:
    """Every logged training step of every trained variant x seed: variant, seed and
    :data:`LOSS_COLUMNS` (empty where a step did not log the term: no action loss in Stage I, no
    Gaussian loss for the base)."""
    import csv
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["variant", "seed", *LOSS_COLUMNS])
    for t in trained:
        history = t.get("history")
        for h in history if isinstance(history, list) else []:
            if isinstance(h, dict):
                w.writerow([t.variant, "" if t.seed is None else t.seed, *(h.get(k, "") for k in LOSS_COLUMNS)])
    return buf.getvalue()


def robustness_report(paths: list[Path], out_dir: Path, reference_dir: Path | None, per_task: bool = False,
                      order: dict[str, list[str]] | None = None, plot: bool = True) -> Report:
    """The paired robustness table (``robustness.{csv,md,tex}``; per task with ``per_task``:
    ``robustness_tasks.*``), the heat map (``robustness_heatmap.{png,pdf}``) and, apart, the published
    LIBERO-Plus / LIBERO-PRO numbers of ``reference_dir`` (``robustness_reference_*``). ``order``: each
    axis's levels in the order to show them (the command passes the canonical one)."""
    from gdbench.report.robustness import (
        reference_tables,
        robustness,
        robustness_table,
        robustness_task_table,
    )

    rob = robustness(load_runs(find_runs(paths)), order, per_task)
    if not rob.results:
        raise ReportError("no perturbed run in these runs (run.json config.perturbations); nothing to compare: "
                          "run with --perturb AXIS=LEVEL beside a clean run of the same trials")
    shown = [robustness_table(rob)] + ([robustness_task_table(rob)] if per_task else [])
    data = [robustness_table(rob, data=True)] + ([robustness_task_table(rob, data=True)] if per_task else [])
    refs = reference_tables(reference_dir)
    files: dict[str, str] = {}
    for d, s in zip(data, shown, strict=True):
        files |= {f"{s.name}.csv": to_csv(d), f"{s.name}.md": to_markdown(s), f"{s.name}.tex": to_latex(s)}
    for t in refs:
        files |= {f"{t.name}.csv": to_csv(t), f"{t.name}.md": to_markdown(t), f"{t.name}.tex": to_latex(t)}
    written = write_files(out_dir, files)
    if plot:
        from gdbench.report.robustness_plot import plot_heatmap  # matplotlib only when plotting

        written += plot_heatmap(rob, out_dir, order)
    text = "\n".join(to_text(t) for t in shown)
    if refs:
        text += ("\n==== Published numbers of other benchmarks (unpaired, on their own scenes; not measured here, "
                 "not comparable with the paired rows above) ====\n\n" + "\n".join(to_text(t) for t in refs))
    return Report(text + "\n", written)
