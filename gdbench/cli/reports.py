"""``gdbench report tables|plots|all|compare|robustness|latency|site``: the report pipeline's commands."""

from __future__ import annotations

from pathlib import Path

import click

from gdbench.cli.base import cli, positive
from gdbench.cli.evaluation import ablate
from gdbench.paths import results_dir


@cli.group()
def report() -> None:
    """Tables, plots and paired comparisons from stored runs."""


def _formats(ctx: click.Context, param: click.Parameter, value: str) -> tuple[str, ...]:
    from gdbench.report.render import FORMATS

    chosen = tuple(f.strip() for f in value.split(",") if f.strip())
    bad = [f for f in chosen if f not in FORMATS]
    if bad or not chosen:
        what = f"unknown format{'s' if len(bad) > 1 else ''} {', '.join(map(repr, bad))}" if bad else \
            f"no format in {value!r}"
        raise click.BadParameter(f"{what}; valid formats: {', '.join(FORMATS)} (comma-separated)")
    return chosen


@report.command("tables")
@click.option("--runs", "runs", multiple=True, type=click.Path(), help="Run dirs or folders of runs "
              "(default: results/runs).")
@click.option("--out", type=click.Path(), help="Output folder (default: results/tables).")
@click.option("--format", "formats", default="csv,md,tex,html", show_default=True, callback=_formats,
              help="Formats of the paper-layout tables (comma-separated: csv, md, tex, html).")
@click.option("--ci", is_flag=True, help="Show the 95% Wilson interval in every measured cell.")
@click.option("--reference", default="paper", show_default=True,
              help="Published rows printed beside measured ones: 'paper' (results/reference/), 'none', or a folder "
                   "of reference CSVs.")
def report_tables(runs: tuple[str, ...], out: str | None, formats: tuple[str, ...], ci: bool,
                  reference: str) -> None:
    """Success tables: the official LIBERO table (Spatial/Object/Goal/Long/Average) with the paper's
    reported rows, gdbench's procedural LIBERO-style scenes in a table of their own, LIBERO-PRO drops,
    group tables for suites with report groups, per-task tables, and flat CSV/Markdown data."""
    from gdbench.paths import reference_dir
    from gdbench.report.pipeline import tables_report

    if reference == "none":
        ref_dir = None
    elif reference == "paper":
        ref_dir = reference_dir()
    else:
        ref_dir = Path(reference)
        if not ref_dir.is_dir():
            raise click.BadParameter(f"{reference!r} is not a folder (use 'paper', 'none' or a folder of CSVs)",
                                     param_hint="--reference")
    rep = tables_report([Path(r) for r in runs] or [results_dir() / "runs"],
                        Path(out) if out else results_dir() / "tables", formats, ci, ref_dir)
    click.echo(rep.output, nl=False)


@report.command("plots")
@click.option("--runs", "runs", multiple=True, type=click.Path(), help="Run dirs or folders of runs "
              "(default: results/runs).")
@click.option("--suite", "suites", multiple=True, help="Only these suites (default: every suite in the runs).")
@click.option("--out", type=click.Path(), help="Output folder (default: results/plots).")
def report_plots(runs: tuple[str, ...], suites: tuple[str, ...], out: str | None) -> None:
    """Per-task success bars with 95% interval whiskers, one colour per policy (PNG and PDF)."""
    from gdbench.report.pipeline import plots_report

    rep = plots_report([Path(r) for r in runs] or [results_dir() / "runs"],
                       Path(out) if out else results_dir() / "plots", list(suites))
    click.echo(rep.output, nl=False)


@report.command("all")
@click.option("--runs", "runs", multiple=True, type=click.Path(), help="Run dirs or folders of runs "
              "(default: results/runs).")
@click.option("--out", type=click.Path(file_okay=False), help="Results root to write tables/, plots/ and "
              "ablations/ into (default: results/).")
@click.option("--ci", is_flag=True, help="Show the 95% Wilson interval in every measured cell.")
@click.pass_context
def report_all(ctx: click.Context, runs: tuple[str, ...], out: str | None, ci: bool) -> None:
    """Everything at once: tables (with the paper's rows), plots, and the grid of every ablation in
    ablations/ whose runs exist under the results root."""
    from gdbench.paths import ablations_dir

    root = Path(out) if out else results_dir()
    run_args = runs or (str(root / "runs"),)
    from gdbench.report.render import FORMATS

    ctx.invoke(report_tables, runs=run_args, out=str(root / "tables"), ci=ci, formats=FORMATS)
    ctx.invoke(report_plots, runs=run_args, out=str(root / "plots"))
    for spec in sorted(ablations_dir().glob("*.toml")):
        from gdbench.protocol.request import EvalRequest
        from gdbench.report.ablation import load_spec

        s = load_spec(spec, EvalRequest.variant_settings())
        if any((root / "runs" / s.run_id(v.name, suite)).is_dir() for v in s.variants for suite in s.suites):
            ctx.invoke(ablate, spec_name=str(spec), out=str(root), report_only=True)


@report.command("compare")
@click.argument("run_a", type=click.Path())
@click.argument("run_b", type=click.Path())
@click.option("--out", type=click.Path(), help="Also write compare.csv and compare.md into this folder.")
@click.option("--sequential", is_flag=True, help="Also replay the pairs in the fixed order (trial 0 of every task, "
              "then trial 1, ...) through the sequential test: when it would have stopped, its decision, trials saved.")
@click.option("--alpha", type=float, default=0.05, show_default=True, help="With --sequential: two-sided level.")
@click.option("--beta", type=float, default=0.2, show_default=True, help="With --sequential: 1 - power per direction.")
@click.option("--effect", type=float, default=0.1, show_default=True,
              help="With --sequential: the minimum difference of success rates of interest.")
@click.option("--max-trials", type=int, callback=positive, help="With --sequential: stop undecided after this many "
              "pairs (default: all), falling back to the exact McNemar test.")
def report_compare(run_a: str, run_b: str, out: str | None, sequential: bool = False, alpha: float = 0.05,
                   beta: float = 0.2, effect: float = 0.1, max_trials: int | None = None) -> None:
    """Paired comparison of two runs on the same trials: B - A with a 95% interval and McNemar's test;
    --sequential: when a sequential test (two one-sided Wald SPRTs on the discordant pairs) would have stopped."""
    from gdbench.report.pipeline import compare_report

    seq = None
    if sequential:
        seq = {"alpha": alpha, "beta": beta, "effect": effect, "max_pairs": max_trials}
        try:
            from gdbench.report.sequential import SequentialDesign

            SequentialDesign.for_baseline(alpha, beta, effect, None, max_trials)
        except ValueError as e:
            raise click.UsageError(str(e)) from None
    rep = compare_report(run_a, run_b, results_dir() / "runs", Path(out) if out else None, seq)
    click.echo(rep.output, nl=False)


@report.command("robustness")
@click.option("--runs", "runs", multiple=True, type=click.Path(), help="Run dirs or folders of runs, clean and "
              "perturbed (default: results/runs).")
@click.option("--out", type=click.Path(), help="Output folder (default: results/robustness).")
@click.option("--holm-across", "holm_across", type=click.Choice(["axes", "tasks"]), default="axes",
              show_default=True, help="'tasks' adds per-task tests, Holm-corrected across the tasks of each "
              "condition (the per-condition rows are always Holm-corrected across the axes and levels).")
@click.option("--reference", default="paper", show_default=True,
              help="Published LIBERO-Plus / LIBERO-PRO numbers printed apart: 'paper' (results/reference/), 'none', "
                   "or a folder of reference CSVs.")
def report_robustness(runs: tuple[str, ...], out: str | None, holm_across: str, reference: str) -> None:
    """Paired robustness: each perturbed run (--perturb) against the clean run of the same policy and trials:
    clean and perturbed rates, the paired difference with its 95% interval, exact McNemar p, Holm across the
    axes and levels, the task mean with a stratified bootstrap interval; an axis x level heat map per policy."""
    from gdbench.paths import reference_dir
    from gdbench.report.pipeline import robustness_report
    from gdbench.suites.perturbations import AXES

    ref_dir = None if reference == "none" else reference_dir() if reference == "paper" else Path(reference)
    if ref_dir is not None and not ref_dir.is_dir():
        raise click.BadParameter(f"{reference!r} is not a folder (use 'paper', 'none' or a folder of CSVs)",
                                 param_hint="--reference")
    order = {name: list(axis.levels) for name, axis in AXES.items()}
    rep = robustness_report([Path(r) for r in runs] or [results_dir() / "runs"],
                            Path(out) if out else results_dir() / "robustness", ref_dir,
                            per_task=holm_across == "tasks", order=order)
    click.echo(rep.output, nl=False)


@report.command("latency")
@click.option("--runs", "runs", multiple=True, type=click.Path(), help="Run dirs or folders of runs, with latency "
              "and at latency 0 (default: results/runs).")
@click.option("--out", type=click.Path(file_okay=False), help="Output folder (default: results/latency).")
def report_latency(runs: tuple[str, ...], out: str | None) -> None:
    """Success against modelled latency: per policy and execution mode (hold, async) a curve with 95% Wilson
    intervals, each point paired with the policy's latency-0 run on the same trials (difference with its 95%
    interval, exact McNemar p); latency.csv, latency.md and a plot (latency.svg, .png)."""
    from gdbench.report.latency import write_latency_report

    out_dir = Path(out) if out else results_dir() / "latency"
    md, written = write_latency_report([Path(r) for r in runs] or [results_dir() / "runs"], out_dir)
    click.echo(md, nl=False)
    click.echo(f"wrote {', '.join(str(p) for p in written)}")


@report.command("site")
@click.option("--runs", "runs", multiple=True, type=click.Path(), help="Run dirs or folders searched for runs "
              "(default: the results root, results/).")
@click.option("--out", type=click.Path(file_okay=False), help="The site's folder (default: results/site).")
@click.option("--reference", default="paper", show_default=True,
              help="Published rows: 'paper' (results/reference/), 'none', or a folder of reference CSVs.")
@click.option("--full", is_flag=True, help="Rebuild every page (default: only runs whose files changed).")
@click.option("--workers", type=int, callback=positive, help="Processes writing episode pages (default: all cores).")
def report_site(runs: tuple[str, ...], out: str | None, reference: str, full: bool, workers: int | None) -> None:
    """A static results site (open OUT/index.html from disk or serve the folder): a leaderboard per benchmark,
    a page per run (provenance, the task x trial grid) and per episode (video, actions, subgoals, error, seed,
    init state), paired comparisons of runs on the same trials, robustness and ablation pages. Rebuilt
    incrementally: runs whose files did not change keep their pages."""
    from gdbench.errors import ReportError
    from gdbench.paths import ablations_dir, reference_dir
    from gdbench.protocol.request import EvalRequest
    from gdbench.report.ablation import AblationSpec, load_spec
    from gdbench.report.load import find_runs
    from gdbench.report.site.build import build_site
    from gdbench.suites.perturbations import AXES

    ref_dir = None if reference == "none" else reference_dir() if reference == "paper" else Path(reference)
    if ref_dir is not None and not ref_dir.is_dir():
        raise click.BadParameter(f"{reference!r} is not a folder (use 'paper', 'none' or a folder of CSVs)",
                                 param_hint="--reference")
    root = results_dir()
    site = Path(out) if out else root / "site"
    run_dirs = [d for d in find_runs([Path(r) for r in runs] or [root])
                if site.resolve() not in d.resolve().parents]
    order = {name: list(axis.levels) for name, axis in AXES.items()}
    specs: list[AblationSpec | str] = []
    for path in sorted(ablations_dir().glob("*.toml")):
        try:
            specs.append(load_spec(path, EvalRequest.variant_settings()))
        except ReportError as exc:  # one bad spec: a note on the ablations page, not a failed site
            specs.append(f"{path.name} not shown: {exc}")
    rep = build_site(run_dirs, site, ref_dir, order, specs, full=full, workers=workers)
    click.echo(rep.text, nl=False)

# ---------------------------------------------------------------------------- list
