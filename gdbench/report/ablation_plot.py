"""Training curves of an ablation's trained variants (``losses.{png,pdf}`` beside the grid).

Two panels over the optimiser step: the flow-matching action loss (logged in Stage II) and the
Gaussian objective ``L_GD`` (logged by variants with Z and an auxiliary loss, Stage I and II); one
line per variant x seed, a colour per variant and a line style per seed, each a moving average
(the window named in the title; the raw per-step losses of a flow-matching policy are noise). A
variant that never logged a term is absent from its panel and named beneath it. matplotlib is
imported only here (the Agg backend: no display needed).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from gdbench.errors import ReportError
from gdbench.report.ablation import TrainedRun

if TYPE_CHECKING:
    from matplotlib.figure import Figure

PANELS = (("action", "action loss (flow matching)"), ("gd", "Gaussian objective L_GD"))
STYLES = ("-", "--", ":", "-.")


def moving_average(values: list[float], window: int) -> list[float]:
    """The mean of each value and the ``window - 1`` before it (fewer at the start)."""
    out, total = [], 0.0
    for i, v in enumerate(values):
        total += v
        if i >= window:
            total -= values[i - window]
        out.append(total / min(i + 1, window))
    return out


def _series(t: TrainedRun, key: str) -> tuple[list[float], list[float]]:
    history = t.get("history")
    points = [(float(h["step"]), float(h[key])) for h in history if isinstance(h, dict)
              and isinstance(h.get(key), int | float) and isinstance(h.get("step"), int | float)] \
        if isinstance(history, list) else []
    return [p[0] for p in points], [p[1] for p in points]


def losses_figure(trained: list[TrainedRun]) -> Figure:
    """The two panels (see the module docstring)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4.2), layout="constrained")
    axes = fig.subplots(1, 2)
    variants = list(dict.fromkeys(t.variant for t in trained))
    colours = {v: f"C{i % 10}" for i, v in enumerate(variants)}
    seeds = list(dict.fromkeys(t.seed for t in trained))
    longest = max((len(_series(t, k)[0]) for t in trained for k, _ in PANELS), default=0)
    window = max(1, longest // 50)
    for ax, (key, title) in zip(axes, PANELS, strict=True):
        absent = []
        for t in trained:
            steps, values = _series(t, key)
            if not steps:
                absent.append(t.label)
                continue
            ax.plot(steps, moving_average(values, window), color=colours[t.variant],
                    linestyle=STYLES[seeds.index(t.seed) % len(STYLES)], linewidth=1.3, label=t.label)
        ax.set_title(f"{title}" + (f", moving average of {window} steps" if window > 1 else ""), fontsize=9)
        ax.set_xlabel("optimiser step")
        ax.set_ylabel(key)
        ax.grid(alpha=0.3)
        shown = [v for t in trained for v in _series(t, key)[1]]
        if shown:
            if min(shown) > 0:
                ax.set_yscale("log")
            ax.legend(fontsize=7)
        if absent:
            ax.text(0.5, -0.22, "not logged: " + ", ".join(absent), transform=ax.transAxes, ha="center",
                    fontsize=7, color="0.4")
    return fig


def plot_losses(trained: list[TrainedRun], out_dir: Path) -> list[Path]:
    """``losses.png`` and ``losses.pdf`` in ``out_dir``; returns the paths written."""
    fig = losses_figure(trained)
    out = Path(out_dir)
    written = []
    try:
        out.mkdir(parents=True, exist_ok=True)
        for ext in ("png", "pdf"):
            fig.savefig(out / f"losses.{ext}", dpi=150)
            written.append(out / f"losses.{ext}")
    except OSError as exc:
        raise ReportError(f"cannot write to {out}: {exc.strerror or exc}") from exc
    return written
