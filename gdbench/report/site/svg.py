"""Inline SVG of an episode's executed actions: the arm's action values and the gripper, per step.

Drawn as plain SVG text (no matplotlib: a site over thousands of episodes draws one per episode).
Lines differ by colour (Okabe-Ito, distinguishable with the common colour-vision deficiencies) and by
dash pattern, and the legend names each, so no line is told apart by colour alone.
"""

from __future__ import annotations

from html import escape

import numpy as np

# Okabe & Ito (2008): a palette distinguishable with protanopia, deuteranopia and tritanopia
PALETTE = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000")
DASHES = ("", "6 3", "2 2", "8 3 2 3", "4 4", "1 3", "10 2")
MAX_POINTS = 500  # a line is drawn through at most this many steps (every k-th step of a longer episode)


def dimension_names(dims: int) -> list[str]:
    """Names of the arm's action dimensions (every dimension but the last, the gripper): the end-effector
    delta of robosuite's OSC_POSE controller for 7-dimensional actions, Meta-World's for 4."""
    arm = dims - 1
    if arm == 6:
        return ["dx", "dy", "dz", "droll", "dpitch", "dyaw"]
    if arm == 3:
        return ["dx", "dy", "dz"]
    return [f"a{i}" for i in range(arm)]


def _lines(xs: np.ndarray, ys: np.ndarray) -> list[str]:
    """Each column of ``ys`` against ``xs`` as an SVG points list, in tenths of a pixel (the polylines are
    scaled back by their transform): "x, y, x, y, ...", numbers separated by commas and spaces as SVG reads
    them. Integers formatted in C (the repr of a list) for every line at once, not point by point: a site
    draws thousands of these."""
    pts = np.empty((ys.shape[1], len(xs), 2), dtype=np.int64)
    pts[:, :, 0] = np.rint(xs * 10)
    pts[:, :, 1] = np.rint(ys.T * 10)
    return [repr(line)[1:-1] for line in pts.reshape(ys.shape[1], -1).tolist()]


def _dash(i: int, scale: int = 1) -> str:
    dash = DASHES[i % len(DASHES)]
    return f' stroke-dasharray="{" ".join(str(scale * int(d)) for d in dash.split())}"' if dash else ""


def _panel(values: np.ndarray, names: list[str], top: float, height: float, left: float, width: float,
           steps: np.ndarray, n_steps: int, title: str, y_range: tuple[float, float]) -> list[str]:
    lo, hi = y_range
    span = hi - lo or 1.0
    xs = left + (steps / max(n_steps - 1, 1)) * width
    ys = top + height - (values - lo) / span * height
    out = [f'<rect x="{left}" y="{top}" width="{width}" height="{height}" fill="none" stroke="#888"/>',
           f'<text x="{left}" y="{top - 6}" class="ttl">{escape(title)}</text>',
           f'<text x="{left - 6}" y="{top + 4}" text-anchor="end">{hi:.2g}</text>',
           f'<text x="{left - 6}" y="{top + height}" text-anchor="end">{lo:.2g}</text>']
    if lo < 0 < hi:
        zero = top + height + lo / span * height
        out += [f'<line x1="{left}" x2="{left + width}" y1="{zero:.1f}" y2="{zero:.1f}" stroke="#bbb"/>',
                f'<text x="{left - 6}" y="{zero + 4:.1f}" text-anchor="end">0</text>']
    for i, (name, pts) in enumerate(zip(names, _lines(xs, ys), strict=True)):
        out.append(f'<g><title>{escape(name)}</title><polyline transform="scale(0.1)" fill="none" '
                   f'stroke="{PALETTE[i % len(PALETTE)]}" stroke-width="14"{_dash(i, 10)} points="{pts}"/></g>')
    return out


def actions_svg(actions: np.ndarray, width: int = 720) -> str:
    """Two panels over the episode's steps: the arm's action dimensions (all but the last) and the gripper
    command (the last), each line with its legend entry. ``actions``: steps x dims (dims >= 1)."""
    a = np.asarray(actions, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] == 0 or a.shape[1] == 0:
        return '<p class="muted">no actions recorded</p>'
    n, dims = a.shape
    stride = max(1, -(-n // MAX_POINTS))
    steps = np.arange(0, n, stride)
    if steps[-1] != n - 1:
        steps = np.append(steps, n - 1)
    a = np.nan_to_num(a[steps], nan=0.0, posinf=0.0, neginf=0.0)
    left, plot_w = 52, width - 52 - 130  # 130 px on the right for the legend
    arm_h, grip_h, gap = 150, 60, 40
    names = dimension_names(dims)
    parts: list[str] = []
    top = 22.0
    if dims > 1:
        bound = float(np.max(np.abs(a[:, :-1]))) or 1.0
        parts += _panel(a[:, :-1], names, top, arm_h, left, plot_w, steps, n, "arm action per step", (-bound, bound))
        for i, name in enumerate(names):
            ly = top + 10 + 16 * i
            parts.append(f'<line x1="{left + plot_w + 12}" x2="{left + plot_w + 40}" y1="{ly}" y2="{ly}" '
                         f'stroke="{PALETTE[i % len(PALETTE)]}" stroke-width="2"{_dash(i)}/>'
                         f'<text x="{left + plot_w + 46}" y="{ly + 4}">{escape(name)}</text>')
        top += arm_h + gap
    g = a[:, -1:]
    g_bound = max(1.0, float(np.max(np.abs(g))))
    parts += _panel(g, ["gripper"], top, grip_h, left, plot_w, steps, n,
                    "gripper command (last action dimension)", (-g_bound, g_bound))
    top += grip_h
    parts.append(f'<text x="{left + plot_w / 2}" y="{top + 30}" text-anchor="middle">executed action '
                 f'(0 to {n - 1}{f", every {stride}th drawn" if stride > 1 else ""})</text>')
    height = int(top + 40)
    return (f'<svg xmlns="http://www.w3.org/2000/svg" class="actions" role="img" viewBox="0 0 {width} {height}" '
            f'width="{width}" height="{height}"><title>executed actions, {n} steps x {dims} dimensions</title>'
            + "".join(parts) + "</svg>")
