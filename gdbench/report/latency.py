"""Success against modelled latency: ``gdbench report latency``.

Runs of one policy on one suite's tasks and trials, made with ``gdbench run --latency-ms MS
--execution hold|async`` (:mod:`gdbench.protocol.latency`), are set beside that policy's run at
latency 0 (a sync run of the same trials). Per execution mode a curve of success rate against the
model's mean latency, with 95% Wilson intervals, and for each point the paired comparison with
latency 0 on the same trials: the difference of rates with its 95% interval and the exact McNemar
p. Writes ``latency.csv``, ``latency.md`` and a plot (``latency.svg``, ``latency.png``) of every curve.
"""

from __future__ import annotations

import csv
import io
import json
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

from gdbench.errors import ReportError
from gdbench.protocol.latency import Latency
from gdbench.protocol.store import RunStore
from gdbench.report.load import find_runs
from gdbench.report.stats import mcnemar_exact, paired_difference, wilson_interval

Key = tuple[str, str, int]


@dataclass(frozen=True)
class LatencyPoint:
    """One run of a curve, paired with the policy's latency-0 run where there is one."""

    group: str  # "<policy> on <suite>"
    execution: str  # sync (the latency-0 point) | hold | async
    model: str  # the latency model's text ("0 ms", "180 ms", "lognormal:mean=180,p95=300")
    mean_ms: float
    successes: int
    trials: int
    interval: tuple[float, float]
    run_id: str
    # against latency 0 on the same trials (None: no such run): both, only 0, only this, neither; p; difference
    paired: tuple[int, int, int, int] | None = None
    p: float | None = None
    delta: tuple[float, float, float] | None = None  # difference of rates and its 95% interval


def _outcomes(store: RunStore) -> dict[Key, bool]:
    latest = {r.key: r for r in store.load()}
    return {k: r.success and r.error is None for k, r in latest.items()}


def latency_points(paths: list[Path]) -> list[LatencyPoint]:
    """Every run under ``paths`` grouped by policy and suite, tasks and trials; a group without a run with
    latency is left out (there is no curve to draw), and so is a run that has stored no episode yet."""
    groups: dict[tuple[str, ...], list[tuple[Latency, str, str, dict[Key, bool]]]] = defaultdict(list)
    for rdir in find_runs(paths):
        store = RunStore.open(rdir, repair=False)
        cfg = store.run_config
        # the same policy: its card, parameters and what it said it runs (labels differ: an ablation names each
        # variant's runs apart)
        key = (cfg.suite, cfg.policy_card, json.dumps(cfg.policy_params, sort_keys=True, default=str),
               cfg.policy_identity, ",".join(cfg.tasks), str(cfg.trials), ",".join(cfg.perturbations))
        outcomes = _outcomes(store)
        if outcomes:  # a run that has just started has no point yet
            groups[key].append((cfg.latency, store.run_id, cfg.policy, outcomes))
    points: list[LatencyPoint] = []
    for key, runs in sorted(groups.items()):
        if not any(lat.active for lat, _, _, _ in runs):
            continue
        zero = next(((rid, label, out) for lat, rid, label, out in runs if not lat.active), None)
        name = zero[1] if zero is not None else runs[0][2]
        group = f"{name} on {key[0]}" + (f" ({key[6]})" if key[6] else "")
        for lat, rid, _, out in sorted(runs, key=lambda r: (r[0].active, r[0].execution, r[0].mean_ms(), r[1])):
            k, n = sum(out.values()), len(out)
            point = LatencyPoint(group, lat.execution if lat.active else "sync",
                                 lat.model_text if lat.active else "0 ms", lat.mean_ms() if lat.active else 0.0,
                                 k, n, wilson_interval(k, n), rid)
            if zero is not None and lat.active:
                base = zero[2]
                shared = sorted(set(base) & set(out))
                a = sum(base[s] and out[s] for s in shared)
                b = sum(base[s] and not out[s] for s in shared)
                c = sum(out[s] and not base[s] for s in shared)
                d = len(shared) - a - b - c
                lo, hi = paired_difference(a, b, c, d)
                diff = (c - b) / len(shared) if shared else 0.0
                point = LatencyPoint(**{**point.__dict__, "paired": (a, b, c, d), "p": mcnemar_exact(b, c),
                                        "delta": (diff, lo, hi)})
            points.append(point)
    return points


COLUMNS = ("policy", "execution", "latency", "mean_ms", "successes", "trials", "rate", "ci_low", "ci_high",
           "vs_0_delta", "vs_0_low", "vs_0_high", "mcnemar_p", "pairs_both_0only_thisonly_neither", "run")


def _row(p: LatencyPoint) -> list[str]:
    rate = p.successes / p.trials if p.trials else 0.0
    delta = [f"{x:+.3f}" for x in p.delta] if p.delta else ["", "", ""]
    return [p.group, p.execution, p.model, f"{p.mean_ms:.1f}", str(p.successes), str(p.trials), f"{rate:.3f}",
            f"{p.interval[0]:.3f}", f"{p.interval[1]:.3f}", *delta, "" if p.p is None else f"{p.p:.4g}",
            "" if p.paired is None else "/".join(map(str, p.paired)), p.run_id]


def latency_csv(points: list[LatencyPoint]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for p in points:
        w.writerow(_row(p))
    return buf.getvalue()


def latency_markdown(points: list[LatencyPoint]) -> str:
    """The curves as a table: success [95% CI] (trials) and the paired difference with latency 0."""
    lines = ["| Policy | Execution | Latency | Success [95% CI] (trials) | vs 0 ms (points) [95% CI] | McNemar p |",
             "|---|---|---|---|---|---|"]
    for p in points:
        rate = 100 * p.successes / p.trials if p.trials else 0.0
        cell = f"{rate:.1f} [{100 * p.interval[0]:.1f}, {100 * p.interval[1]:.1f}] ({p.trials})"
        vs = f"{100 * p.delta[0]:+.1f} [{100 * p.delta[1]:+.1f}, {100 * p.delta[2]:+.1f}]" if p.delta else "-"
        lines.append(f"| {p.group} | {p.execution} | {p.model} | {cell} | {vs} | "
                     f"{'-' if p.p is None else f'{p.p:.3g}'} |")
    return "\n".join(lines) + ("\n\nPaired on the same trials with the policy's latency-0 (sync) run; latency is "
                               "modelled (drawn from each trial's seed), so every machine gives these numbers.\n")


def latency_figure(points: list[LatencyPoint]):  # type: ignore[no-untyped-def]
    """Success against mean latency: one line per policy and execution mode, Wilson intervals as bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    styles = {"hold": "s--", "async": "o-"}
    for group in dict.fromkeys(p.group for p in points):
        mine = [p for p in points if p.group == group]
        zero = [p for p in mine if p.execution == "sync"]
        for mode in ("hold", "async"):
            curve = zero + sorted((p for p in mine if p.execution == mode), key=lambda p: p.mean_ms)
            if len(curve) == len(zero):
                continue
            xs = [p.mean_ms for p in curve]
            ys = [100 * p.successes / p.trials for p in curve]
            err = [[y - 100 * p.interval[0] for y, p in zip(ys, curve, strict=True)],
                   [100 * p.interval[1] - y for y, p in zip(ys, curve, strict=True)]]
            ax.errorbar(xs, ys, yerr=err, fmt=styles[mode], capsize=3, label=f"{group}, {mode}")
    ax.set_xlabel("modelled latency per query (mean, ms)")
    ax.set_ylabel("success (%), 95% Wilson interval")
    ax.set_ylim(-2, 102)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def write_latency_report(paths: list[Path], out_dir: Path) -> tuple[str, list[Path]]:
    """The report of the runs under ``paths`` into ``out_dir``; returns the Markdown and the files written."""
    points = latency_points(paths)
    if not points:
        raise ReportError(f"no runs with latency under {', '.join(map(str, paths))}: make them with "
                          f"`gdbench run ... --latency-ms MS --execution hold|async` (and one at latency 0 to pair "
                          f"with)")
    import matplotlib.pyplot as plt

    md = latency_markdown(points)
    written = [out_dir / "latency.csv", out_dir / "latency.md", out_dir / "latency.svg", out_dir / "latency.png"]
    fig = latency_figure(points)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        written[0].write_text(latency_csv(points))
        written[1].write_text(md)
        fig.savefig(written[2])
        fig.savefig(written[3], dpi=150)
    except OSError as e:
        raise ReportError(f"cannot write the latency report to {out_dir}: {e.strerror or e}") from None
    finally:
        plt.close(fig)
    return md, written
