"""Ablation specs (``ablations/*.toml``) and the grid the paper prints from their runs.

A spec names its switches and its variants; each variant is a policy card (a server per
checkpoint, a local checkpoint, any policy) with parameter overrides and the switches it has on::

    [ablation]
    name = "gaussiandream_libero"
    suites = ["libero_spatial", "libero_object", "libero_goal", "libero_long"]
    switches = ["Current Reconstruction", "Future Prediction", "Rendering Branch", "Depth Branch"]
    reference = "gaussiandream_libero_ablation"   # optional: results/reference/<name>.csv

    [[variants]]
    name = "A"
    policy = "gaussiandream"
    args = { port = 8001 }
    on = ["Current Reconstruction"]

``gdbench ablate`` runs (or resumes) the protocol of each variant on each suite into the run
``ablate-<name>-<variant>-<suite>``; :func:`grid` turns those runs into the table: the switches
as check/cross rows, one column per variant, the measured rate per suite and their average
beneath (and the reported average when the spec names reference numbers).
"""

from __future__ import annotations

import csv
import io
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gdbench.errors import AblationSpecError, choices_text, did_you_mean
from gdbench.report.render import tex_escape
from gdbench.report.tables import Aggregates, ReportError, Stats

SUITE_TITLES = {"libero_spatial": "LIBERO-Spatial", "libero_object": "LIBERO-Object", "libero_goal": "LIBERO-Goal",
                "libero_long": "LIBERO-Long"}


@dataclass(frozen=True)
class Variant:
    name: str
    policy: str
    args: dict[str, Any] = field(default_factory=dict)
    on: tuple[str, ...] = ()
    seed: int = 0


@dataclass(frozen=True)
class AblationSpec:
    name: str
    description: str
    suites: tuple[str, ...]
    switches: tuple[str, ...]
    variants: tuple[Variant, ...]
    trials: int | None = None
    tasks: tuple[str, ...] = ()
    reference: str = ""
    path: str = ""

    def run_id(self, variant: str, suite: str) -> str:
        return f"ablate-{self.name}-{variant}-{suite}"

    def label(self, variant: str) -> str:
        """The policy name of a variant's runs in tables."""
        return f"{self.name}:{variant}"


def load_spec(path: Path) -> AblationSpec:
    """Read and validate an ablation spec; every mistake names the file and field."""
    def err(msg: str, where: str) -> AblationSpecError:
        return AblationSpecError(f"{path}: field {where!r}: {msg}")

    if not path.is_file():
        raise AblationSpecError(f"no such ablation spec: {path}")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as e:
        raise AblationSpecError(f"{path}: not valid TOML: {e}") from None
    unknown = set(data) - {"ablation", "variants"}
    if unknown:
        raise err(f"unknown table(s) {sorted(unknown)}; valid: ablation, variants", min(unknown))
    head = data.get("ablation")
    if not isinstance(head, dict):
        raise AblationSpecError(f"{path}: missing [ablation] table (name, suites, switches)")
    allowed = {"name", "description", "suites", "switches", "trials", "tasks", "reference"}
    for k in head:
        if k not in allowed:
            raise err(f"unknown key{did_you_mean(k, allowed)}; valid keys: {choices_text(allowed)}", f"ablation.{k}")
    name = head.get("name")
    if not isinstance(name, str) or not name.replace("_", "").isalnum():
        raise err(f"expected a lower_snake_case name, got {name!r}", "ablation.name")
    suites = head.get("suites")
    if not isinstance(suites, list) or not suites or not all(isinstance(s, str) for s in suites):
        raise err(f"expected a non-empty list of suite names, got {suites!r}", "ablation.suites")
    switches = head.get("switches")
    if not isinstance(switches, list) or not switches or not all(isinstance(s, str) for s in switches):
        raise err(f"expected a non-empty list of switch names, got {switches!r}", "ablation.switches")
    trials = head.get("trials")
    if trials is not None and (not isinstance(trials, int) or trials <= 0):
        raise err(f"expected a positive integer, got {trials!r}", "ablation.trials")
    tasks = head.get("tasks", [])
    if not isinstance(tasks, list) or not all(isinstance(t, str) for t in tasks):
        raise err(f"expected a list of task names, got {tasks!r}", "ablation.tasks")
    raw = data.get("variants")
    if not isinstance(raw, list) or not raw:
        raise AblationSpecError(f"{path}: needs at least one [[variants]] entry (name, policy, on)")
    variants, seen = [], set()
    for i, v in enumerate(raw):
        where = f"variants[{i}]"
        if not isinstance(v, dict):
            raise err("expected a table", where)
        for k in v:
            if k not in {"name", "policy", "args", "on", "seed"}:
                raise err(f"unknown key{did_you_mean(k, ['name', 'policy', 'args', 'on', 'seed'])}; valid keys: "
                          f"args, name, on, policy, seed", f"{where}.{k}")
        vname, policy = v.get("name"), v.get("policy")
        if not isinstance(vname, str) or not vname or not vname.replace("_", "").replace("-", "").isalnum():
            raise err(f"expected a short name (letters, digits, - and _), got {vname!r}", f"{where}.name")
        if vname in seen:
            raise err(f"duplicate variant name {vname!r}", f"{where}.name")
        seen.add(vname)
        if not isinstance(policy, str) or not policy:
            raise err(f"expected a policy card name or path, got {policy!r}", f"{where}.policy")
        args = v.get("args", {})
        if not isinstance(args, dict):
            raise err(f"expected a table of card parameters, got {args!r}", f"{where}.args")
        on = v.get("on", [])
        if not isinstance(on, list):
            raise err(f"expected a list of switch names, got {on!r}", f"{where}.on")
        for sw in on:
            if sw not in switches:
                raise err(f"unknown switch {sw!r}{did_you_mean(str(sw), switches)}; switches: {', '.join(switches)}",
                          f"{where}.on")
        variants.append(Variant(vname, policy, dict(args), tuple(on), int(v.get("seed", 0))))
    return AblationSpec(name, str(head.get("description", "")), tuple(suites), tuple(switches), tuple(variants),
                        trials, tuple(tasks), str(head.get("reference", "")), str(path))


# ----------------------------------------------------------------------------- the grid


@dataclass
class Grid:
    spec: AblationSpec
    rates: dict[tuple[str, str], Stats]  # (variant, suite) -> pooled stats
    reported: dict[str, float] = field(default_factory=dict)  # variant -> published average (fraction)

    def average(self, variant: str) -> float | None:
        stats = [self.rates.get((variant, s)) for s in self.spec.suites]
        if any(s is None for s in stats):
            return None
        return sum(s.rate for s in stats if s is not None) / len(stats)

    def rows(self, check: str = "yes", cross: str = "no") -> tuple[list[str], list[list[str]]]:
        """Header and rows as the paper prints the grid (text cells)."""
        header = ["", *(v.name for v in self.spec.variants)]
        rows = [[sw, *(check if sw in v.on else cross for v in self.spec.variants)] for sw in self.spec.switches]
        for s in self.spec.suites:
            cells = []
            for v in self.spec.variants:
                st = self.rates.get((v.name, s))
                cells.append("-" if st is None else f"{100 * st.rate:.1f} ({st.trials})")
            rows.append([SUITE_TITLES.get(s, s), *cells])
        if len(self.spec.suites) > 1:
            rows.append(["Average", *("-" if (a := self.average(v.name)) is None else f"{100 * a:.1f}"
                                      for v in self.spec.variants)])
        if self.reported:
            rows.append(["Reported average", *(f"{100 * self.reported[v.name]:.1f}" if v.name in self.reported
                                               else "-" for v in self.spec.variants)])
        return header, rows


def grid(spec: AblationSpec, agg: Aggregates, reference_dir: Path | None) -> Grid:
    """The grid from aggregated runs (policy names ``<spec>:<variant>``) and optional published averages."""
    rates = {}
    for v in spec.variants:
        for s in spec.suites:
            st = agg.per_suite.get((spec.label(v.name), s))
            if st is not None:
                rates[(v.name, s)] = st
    reported: dict[str, float] = {}
    if spec.reference and reference_dir is not None:
        path = reference_dir / f"{spec.reference}.csv"
        try:
            with open(path, newline="", encoding="utf-8") as f:
                for row in csv.DictReader(f):
                    if row.get("variant") and row.get("average"):
                        reported[row["variant"]] = float(row["average"]) / 100.0
        except OSError as exc:
            raise ReportError(f"cannot read reference numbers {path}: {exc.strerror or exc}") from exc
        except ValueError as exc:
            raise ReportError(f"{path}: 'average' must be a percentage ({exc})") from exc
    return Grid(spec, rates, reported)


def to_csv(g: Grid) -> str:
    header, rows = g.rows("1", "0")
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["row", *header[1:]])
    w.writerows(rows)
    return buf.getvalue()


def to_markdown(g: Grid) -> str:
    header, rows = g.rows("✓", "✗")
    lines = ["| " + " | ".join(header) + " |", "| --- |" + " :---: |" * (len(header) - 1)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return f"**Ablation {g.spec.name}**\n\n" + "\n".join(lines) + "\n"


def to_text(g: Grid) -> str:
    header, rows = g.rows("✓", "✗")
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    lines = ["  ".join([r[0].ljust(widths[0]), *(c.center(w) for c, w in zip(r[1:], widths[1:], strict=True))])
             for r in [header, *rows]]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return f"ablation {g.spec.name}\n" + "\n".join(x.rstrip() for x in lines) + "\n"


def to_latex(g: Grid) -> str:
    """A booktabs grid (needs ``booktabs`` and ``amssymb``); the best measured average in bold."""
    header, rows = g.rows(r"\checkmark", r"$\times$")
    n = len(header) - 1
    avgs = [g.average(v.name) for v in g.spec.variants]
    best = max((a for a in avgs if a is not None), default=None)
    out = [r"\begin{table}[t]", r"\centering", rf"\caption{{Ablation {tex_escape(g.spec.name)}}}",
           r"\begin{tabular}{l" + "c" * n + "}", r"\toprule",
           " & ".join(["", *(tex_escape(h) for h in header[1:])]) + r" \\", r"\midrule"]
    k = len(g.spec.switches)
    for i, r in enumerate(rows):
        if i == k:
            out.append(r"\midrule")
        label = tex_escape(r[0])
        cells = r[1:] if i < k else [tex_escape(c) for c in r[1:]]
        if r[0] == "Average" and best is not None:
            cells = [rf"\textbf{{{c}}}" if a is not None and abs(a - best) < 1e-12 else c
                     for c, a in zip(cells, avgs, strict=True)]
        out.append(" & ".join([label, *cells]) + r" \\")
    out += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
    return "\n".join(out) + "\n"
