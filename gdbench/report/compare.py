"""Paired comparison of two runs on the same trials: ``gdbench report compare RUN_A RUN_B``.

Both runs must have evaluated exactly the same episodes: the same (suite, task, trial) keys with
the same init-state hashes. Per task and overall it reports the success rates, the difference
``B - A`` with Newcombe's paired 95% interval, the discordant counts (``b``: only A succeeded,
``c``: only B succeeded) and the exact McNemar p-value.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

from gdbench.protocol.store import RunStore, StoreError
from gdbench.report.stats import Paired
from gdbench.report.tables import ReportError


@dataclass(frozen=True)
class Comparison:
    run_a: str
    run_b: str
    per_task: list[tuple[str, str, Paired]]  # (suite, task, paired counts)

    @property
    def overall(self) -> Paired:
        total = Paired(0, 0, 0, 0)
        for _, _, p in self.per_task:
            total = total + p
        return total


def _load(run_dir: Path) -> tuple[str, dict[tuple[str, str, int], tuple[bool, str]]]:
    try:
        store = RunStore.open(run_dir, repair=False)
        results = store.load()
    except StoreError as exc:
        raise ReportError(str(exc)) from exc
    return store.run_id, {r.key: (bool(r.success and r.error is None), r.init_state_hash) for r in results}


def compare_runs(run_a: Path, run_b: Path) -> Comparison:
    """Pair the episodes of two runs; refuse (naming the differences) unless they are the same trials."""
    id_a, a = _load(run_a)
    id_b, b = _load(run_b)
    only_a, only_b = sorted(set(a) - set(b)), sorted(set(b) - set(a))
    if only_a or only_b:
        def show(keys: list[tuple[str, str, int]]) -> str:
            return ", ".join(f"{s}/{t}#{i}" for s, t, i in keys[:5]) + (" ..." if len(keys) > 5 else "")
        parts = [f"{len(only_a)} only in {id_a} ({show(only_a)})" if only_a else "",
                 f"{len(only_b)} only in {id_b} ({show(only_b)})" if only_b else ""]
        raise ReportError("the two runs did not evaluate the same trials: "
                          + "; ".join(p for p in parts if p) + ". Compare runs of the same tasks and trials "
                          "(e.g. finish both with `gdbench run --resume`).")
    differing = sorted(k for k in a if a[k][1] and b[k][1] and a[k][1] != b[k][1])
    if differing:
        s, t, i = differing[0]
        raise ReportError(f"the two runs started {len(differing)} trial(s) from different init states (first: "
                          f"{s}/{t} trial {i}); they evaluated different suite versions, so they are not paired")
    counts: dict[tuple[str, str], list[int]] = {}
    for key in sorted(a):
        sa, sb = a[key][0], b[key][0]
        c = counts.setdefault(key[:2], [0, 0, 0, 0])
        c[0 if sa and sb else 1 if sa else 2 if sb else 3] += 1
    return Comparison(id_a, id_b, [(s, t, Paired(*c)) for (s, t), c in counts.items()])


COLUMNS = ["suite", "task", "trials", "rate_a", "rate_b", "difference", "ci_low", "ci_high", "only_a", "only_b",
           "mcnemar_p"]


def _row(suite: str, task: str, p: Paired) -> list[str]:
    lo, hi = p.ci
    return [suite, task, str(p.n), f"{100 * p.rate_a:.1f}", f"{100 * p.rate_b:.1f}", f"{100 * p.difference:+.1f}",
            f"{100 * lo:+.1f}", f"{100 * hi:+.1f}", str(p.only_a), str(p.only_b), f"{p.p_value:.4g}"]


def comparison_rows(c: Comparison) -> list[list[str]]:
    return [_row(s, t, p) for s, t, p in c.per_task] + [_row("all", "all", c.overall)]


def to_text(c: Comparison) -> str:
    rows = comparison_rows(c)
    header = ["suite", "task", "n", "A %", "B %", "B-A", "95% CI", "only A", "only B", "McNemar p"]
    body = [[r[0], r[1], r[2], r[3], r[4], r[5], f"[{r[6]}, {r[7]}]", r[8], r[9], r[10]] for r in rows]
    widths = [max(len(x[i]) for x in [header, *body]) for i in range(len(header))]
    lines = [f"A = {c.run_a}", f"B = {c.run_b}",
             "  ".join(h.ljust(w) if i < 2 else h.rjust(w) for i, (h, w) in enumerate(zip(header, widths, strict=True)))]
    for r in body:
        lines.append("  ".join(x.ljust(w) if i < 2 else x.rjust(w) for i, (x, w) in enumerate(zip(r, widths, strict=True))))
    lines.append("difference B-A in percentage points with Newcombe's paired 95% interval; exact two-sided McNemar "
                 "test on the discordant trials")
    return "\n".join(lines) + "\n"


def to_csv(c: Comparison) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    w.writerows(comparison_rows(c))
    return buf.getvalue()


def to_markdown(c: Comparison) -> str:
    rows = comparison_rows(c)
    lines = [f"A = `{c.run_a}`, B = `{c.run_b}`", "", "| " + " | ".join(COLUMNS) + " |",
             "| --- | --- |" + " ---: |" * (len(COLUMNS) - 2)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"
