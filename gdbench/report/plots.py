"""Per-task success bars with 95% Wilson whiskers, one colour per policy (PNG and PDF).

``gdbench report plots`` writes ``<out>/<suite>.png`` and ``<out>/<suite>.pdf`` for every suite
in the runs. matplotlib is imported only here (the Agg backend: no display needed).
"""

from __future__ import annotations

from pathlib import Path

from gdbench.errors import ReportError
from gdbench.report.aggregate import Aggregates


def plot_suite(agg: Aggregates, suite: str, out_dir: Path) -> list[Path]:
    """Grouped bars (tasks on x, one bar per policy) with interval whiskers; returns the files."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    rows = [r for r in agg.per_task if r.suite == suite]
    if not rows:
        raise ReportError(f"no episodes of suite {suite!r} in these runs")
    tasks = list(dict.fromkeys(r.task for r in rows))
    policies = [p for p in agg.policies if any(r.policy == p for r in rows)]
    stats = {(r.policy, r.task): r.stats for r in rows}
    width = 0.8 / len(policies)
    x = np.arange(len(tasks))
    fig, ax = plt.subplots(figsize=(max(6.0, 0.9 * len(tasks) + 2) + 2.2, 4.2))
    colours = plt.get_cmap("tab10")
    for i, p in enumerate(policies):
        rates, lo, hi = [], [], []
        for t in tasks:
            s = stats.get((p, t))
            if s is None:
                rates.append(np.nan)
                lo.append(0.0)
                hi.append(0.0)
                continue
            a, b = s.ci
            rates.append(100 * s.rate)
            lo.append(100 * (s.rate - a))
            hi.append(100 * (b - s.rate))
        ax.bar(x + (i - (len(policies) - 1) / 2) * width, rates, width, yerr=[lo, hi], capsize=2,
               color=colours(i % 10), label=p, error_kw={"elinewidth": 0.8})
    ax.set_xticks(x)
    ax.set_xticklabels(tasks, rotation=35, ha="right", fontsize=8)
    ax.set_ylim(0, 105)
    ax.set_ylabel("success rate (%)")
    ax.set_title(f"{suite}: success per task (95% Wilson intervals)")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    paths = [out_dir / f"{suite}.png", out_dir / f"{suite}.pdf"]
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        fig.savefig(paths[0], dpi=150)
        fig.savefig(paths[1])
    except OSError as exc:
        raise ReportError(f"cannot write plots to {out_dir}: {exc.strerror or exc}") from exc
    finally:
        plt.close(fig)
    return paths


def plot_all(agg: Aggregates, out_dir: Path, suites: list[str] | None = None) -> list[Path]:
    written: list[Path] = []
    for suite in suites or agg.suites:
        written += plot_suite(agg, suite, out_dir)
    return written
