"""Build the static results site: ``gdbench report site --runs results/ --out site/``.

Layout of the output folder (every link relative, so it opens from ``file://`` and from any web server)::

    index.html                          the benchmarks, their runs, the other pages
    leaderboard-<family>.html           one benchmark's runs (and its published rows), sortable, filterable
    runs/<run>/index.html               a run: provenance and the task x trial grid
    runs/<run>/episodes/<suite>/<task>/<trial>.html   one episode
    runs/<run>/media/<suite>/<task>/    the run's videos and rerun recordings (hard links, else copies)
    compare/<run A>__<run B>.html       two runs on the same trials, paired
    robustness.html, ablations.html     the paired perturbation tables, ablation grids, latency curves
    plots/*.svg                         their figures
    assets/site.css, assets/site.js
    .gdbench-site.json                  the manifest: what each page was built from

Rebuilt incrementally: a run whose files (run.json, episodes.jsonl, its videos, recordings and actions),
row label and the site's own code are as the manifest records keeps its episode pages and media; its run
page is rewritten only when the pages linking from it (its comparisons) changed. The pages over all runs
(leaderboards, comparisons of changed runs, robustness, ablations) are rebuilt whenever anything changed.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
import shlex
import shutil
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from gdbench.errors import ReportError, count
from gdbench.protocol.results import EpisodeResult
from gdbench.report.ablation import AblationSpec
from gdbench.report.aggregate import aggregate
from gdbench.report.benchmarks import suite_title
from gdbench.report.compare import Comparison, Outcomes, paired_counts
from gdbench.report.layouts import comparison_summary, comparison_table, paper_tables
from gdbench.report.load import episodes_of, protocols_of
from gdbench.report.render import to_html
from gdbench.report.site.data import (
    FAMILIES,
    FAMILY,
    BoardRow,
    Family,
    Key,
    SiteRun,
    board_rows,
    compare_pairs,
    family_of,
    outcome,
    read_runs,
    reported_rows,
    slug,
)
from gdbench.report.site.svg import actions_svg
from gdbench.report.stats import wilson_interval
from gdbench.report.table import pct

MANIFEST = ".gdbench-site.json"
HERE = Path(__file__).parent
SYMBOL = {"success": "✓", "failure": "✗", "error": "!"}


# ----------------------------------------------------------------------------- the site's own code


def builder_hash() -> str:
    """A digest of what pages are made with (these modules, the templates and assets, gdbench's version):
    a change of any of them rebuilds every page."""
    try:
        version = metadata.version("gdbench")
    except metadata.PackageNotFoundError:
        version = ""
    h = hashlib.sha256(version.encode())
    for path in sorted(p for p in HERE.rglob("*") if p.is_file() and p.suffix in (".py", ".html", ".js", ".css")):
        h.update(path.relative_to(HERE).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def _environment() -> Any:
    import jinja2

    env = jinja2.Environment(loader=jinja2.FileSystemLoader(HERE / "templates"),
                             autoescape=jinja2.select_autoescape(["html"]), trim_blocks=True, lstrip_blocks=True,
                             undefined=jinja2.StrictUndefined, auto_reload=False)
    env.filters["pct"] = lambda x: "-" if x is None else pct(x)
    env.filters["ci"] = lambda ci: "-" if ci is None else f"[{pct(ci[0])}, {pct(ci[1])}]"
    env.filters["json"] = lambda v: json.dumps(v, indent=1, sort_keys=False, default=str)
    env.filters["shell"] = lambda p: shlex.quote(str(p))
    return env


# ----------------------------------------------------------------------------- files


@dataclass
class Writer:
    """Writes the site's files under ``out``, remembering every path it wrote."""

    out: Path
    written: set[str] = field(default_factory=set)
    pages: int = 0

    def text(self, rel: str, text: str) -> None:
        path = self.out / rel
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding="utf-8")
        except OSError as exc:
            raise ReportError(f"cannot write {path}: {exc.strerror or exc}") from exc
        self.written.add(rel)
        self.pages += rel.endswith(".html")

    def media(self, rel: str, src: Path) -> None:
        """A hard link to ``src`` (a copy on another file system); kept when it is already that file."""
        dst = self.out / rel
        self.written.add(rel)
        try:
            s = src.stat()
            try:
                d = dst.stat()
                if (d.st_ino == s.st_ino and d.st_dev == s.st_dev) or (d.st_size == s.st_size
                                                                        and d.st_mtime_ns == s.st_mtime_ns):
                    return
                dst.unlink()
            except FileNotFoundError:
                pass
            dst.parent.mkdir(parents=True, exist_ok=True)
            try:
                os.link(src, dst)
            except OSError:
                shutil.copy2(src, dst)
        except OSError as exc:
            raise ReportError(f"cannot place {src} in the site as {dst}: {exc.strerror or exc}") from exc

    def keep(self, rels: Sequence[str]) -> None:
        """Files of an unchanged run, left as they are."""
        self.written.update(rels)


def _prune(out: Path, old: set[str], new: set[str]) -> int:
    """Delete the files an earlier build wrote that this one did not (a removed run, a comparison gone)."""
    gone = 0
    for rel in sorted(old - new):
        if rel.startswith("/") or ".." in Path(rel).parts:  # never outside the site, whatever the manifest says
            continue
        path = out / rel
        try:
            path.unlink()
            gone += 1
        except FileNotFoundError:
            continue
        except OSError as exc:
            raise ReportError(f"cannot delete {path} (left by an earlier build): {exc.strerror or exc}") from exc
        parent = path.parent
        while parent != out and parent.is_dir() and not any(parent.iterdir()):
            parent.rmdir()
            parent = parent.parent
    return gone


def _read_manifest(out: Path) -> dict[str, Any]:
    path = out / MANIFEST
    if not path.is_file():
        if out.is_dir() and any(out.iterdir()):
            raise ReportError(f"{out} is not empty and holds no {MANIFEST}: not a site gdbench built; give an empty "
                              f"or new folder with --out (a site's folder is rewritten and pruned)")
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}  # unreadable: build everything again
    return data if isinstance(data, dict) else {}


# ----------------------------------------------------------------------------- paths of pages


def run_page(run: SiteRun) -> str:
    return f"runs/{run.slug}/index.html"


def episode_page(run: SiteRun, key: Key) -> str:
    suite, task, trial = key
    return f"runs/{run.slug}/episodes/{slug(suite)}/{slug(task)}/{trial:03d}.html"


def media_path(run: SiteRun, key: Key, src: Path) -> str:
    return f"runs/{run.slug}/media/{slug(key[0])}/{slug(key[1])}/{src.name}"


def compare_page(a: SiteRun, b: SiteRun) -> str:
    return f"compare/{a.slug}__{b.slug}.html"


def family_page(fam: Family) -> str:
    return f"leaderboard-{fam.key}.html"


def _root(rel: str) -> str:
    """The prefix leading from the page ``rel`` back to the site's root."""
    return "../" * rel.count("/")


# ----------------------------------------------------------------------------- run and episode pages


@dataclass(frozen=True)
class GridCell:
    outcome: str  # success | failure | error | missing
    symbol: str
    href: str
    title: str


def _grid(run: SiteRun) -> list[dict[str, Any]]:
    """Per suite of the run: its tasks (rows) x trials (columns) of cells, each linking its episode."""
    by_key = run.by_key
    cfg = run.config
    out = []
    for suite in run.suites:
        if suite == run.info.suite and cfg.get("tasks"):
            tasks = list(cfg["tasks"]) + sorted({k[1] for k in by_key if k[0] == suite} - set(cfg["tasks"]))
        else:
            tasks = sorted({k[1] for k in by_key if k[0] == suite})
        trials = max([int(cfg.get("trials") or 0) if suite == run.info.suite else 0]
                     + [k[2] + 1 for k in by_key if k[0] == suite])
        rows = []
        for task in tasks:
            cells = []
            k = n = 0
            for i in range(trials):
                r = by_key.get((suite, task, i))
                if r is None:
                    cells.append(GridCell("missing", "·", "", f"{task} trial {i}: not run"))
                    continue
                o = outcome(r)
                n += 1
                k += o == "success"
                what = f"{o} ({r.steps} steps)" if r.error is None else f"error: {r.error.type}"
                cells.append(GridCell(o, SYMBOL[o], episode_page(run, r.key), f"{task} trial {i}: {what}"))
            rows.append({"task": task, "cells": cells, "successes": k, "trials": n})
        out.append({"suite": suite, "title": suite_title(suite), "trials": trials, "rows": rows})
    return out


def _quantile(ordered: list[float], q: float) -> float:
    """The ``q`` quantile of sorted values, linearly interpolated (numpy's default method)."""
    pos = q * (len(ordered) - 1)
    lo = int(pos)
    hi = min(lo + 1, len(ordered) - 1)
    return ordered[lo] + (ordered[hi] - ordered[lo]) * (pos - lo)


def _query_summary(values: tuple[float, ...]) -> str:
    if not values:
        return ""
    v = sorted(values)
    return (f"{len(v)} queries: median {_quantile(v, 0.5):.2f} ms, p95 {_quantile(v, 0.95):.2f} ms, "
            f"max {v[-1]:.2f} ms")


def _episode_context(run: SiteRun, r: EpisodeResult, rel: str, prev: str, nxt: str) -> dict[str, Any]:
    key = r.key
    video = run.videos.get(key)
    rec = run.recordings.get(key)
    act = run.actions.get(key)
    svg = ""
    if act is not None:
        try:
            with np.load(act) as z:
                svg = actions_svg(z["actions"])
        except (OSError, ValueError, KeyError) as exc:
            svg = f'<p class="muted">the actions file {act.name} cannot be read: {type(exc).__name__}</p>'
    subgoals = [{"name": name, "end": bool(end), "ever": bool(r.subgoals_ever.get(name, end))}
                for name, end in r.subgoals.items()]
    subgoals += [{"name": name, "end": None, "ever": bool(ever)} for name, ever in r.subgoals_ever.items()
                 if name not in r.subgoals]
    run_dir = run.resolved_dir
    return {
        "root": _root(rel), "run": run, "r": r, "outcome": outcome(r), "symbol": SYMBOL[outcome(r)],
        "run_href": run_page(run), "prev": prev, "next": nxt,
        "video": media_path(run, key, video) if video is not None else "",
        "recording": media_path(run, key, rec) if rec is not None else "",
        "recording_src": rec.resolve() if rec is not None else None,
        "replay": (f"gdbench replay {shlex.quote(str(run_dir))} --task {shlex.quote(key[1])} --trial {key[2]}"
                   if act is not None else ""),
        "actions_svg": svg, "subgoals": subgoals,
        "queries": _query_summary(r.query_ms), "server": _query_summary(r.query_server_ms),
        "latency": _query_summary(r.latency_ms),
        "family": family_of(r.suite, run.declared_family),
    }


def _provenance(run: SiteRun) -> dict[str, Any]:
    """run.json's parts as the run page lists them."""
    meta = run.meta
    cfg = dict(run.config)
    simple = {k: v for k, v in cfg.items() if not isinstance(v, (dict, list)) or k in ("tasks", "perturbations")}
    nested = {k: v for k, v in cfg.items() if k not in simple}
    return {"config": simple, "nested": nested, "sources": cfg.get("sources") or {},
            "versions": meta.get("versions") or {}, "git_revision": meta.get("git_revision"),
            "machine": meta.get("machine") or {}, "queries": meta.get("queries") or {},
            "created": meta.get("created"), "run_dir": str(run.resolved_dir)}


def _episode_pages(env: Any, w: Writer, run: SiteRun, start: int = 0, stop: int | None = None) -> None:
    """The pages of the run's episodes ``start:stop`` (in key order)."""
    keys = sorted(run.by_key)
    by_key = run.by_key
    tmpl = env.get_template("episode.html")
    pages = [episode_page(run, k) for k in keys]
    for i in range(start, len(keys) if stop is None else min(stop, len(keys))):
        rel = pages[i]
        ctx = _episode_context(run, by_key[keys[i]], rel, pages[i - 1] if i else "",
                               pages[i + 1] if i + 1 < len(keys) else "")
        w.text(rel, tmpl.render(**ctx))


def _media(w: Writer, run: SiteRun) -> None:
    for found in (run.videos, run.recordings):
        for key, src in found.items():
            w.media(media_path(run, key, src), src)


CHUNK = 500  # episode pages per job of a parallel build
PARALLEL_FROM = 2000  # a build of fewer episode pages runs in this process
_JOBS: list[SiteRun] = []  # the runs a parallel build's forked workers render (set before the fork)


def _job(args: tuple[str, int, int, int]) -> tuple[list[str], int]:
    out, index, start, stop = args
    w = Writer(Path(out))
    _episode_pages(_environment(), w, _JOBS[index], start, stop)
    return sorted(w.written), w.pages


def build_runs(env: Any, w: Writer, runs: list[SiteRun], workers: int) -> dict[str, list[str]]:
    """Episode pages and media of ``runs``, in ``workers`` forked processes when there are many episodes;
    returns each run's files (by its slug)."""
    global _JOBS
    files: dict[str, set[str]] = {r.slug: set() for r in runs}
    total = sum(len(r.results) for r in runs)
    if workers > 1 and total >= PARALLEL_FROM and "fork" in multiprocessing.get_all_start_methods():
        jobs = [(str(w.out), i, a, a + CHUNK) for i, r in enumerate(runs) for a in range(0, len(r.results), CHUNK)]
        for r in runs:
            _ = r.by_key  # computed once, before the fork
        _JOBS = runs
        try:
            with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork")) as pool:
                for (_, i, _, _), (written, pages) in zip(jobs, pool.map(_job, jobs), strict=True):
                    files[runs[i].slug].update(written)
                    w.keep(written)
                    w.pages += pages
        finally:
            _JOBS = []
    else:
        for r in runs:
            before = set(w.written)
            _episode_pages(env, w, r)
            files[r.slug] = w.written - before
    for r in runs:
        before = set(w.written)
        _media(w, r)
        files[r.slug] |= w.written - before
    return {k: sorted(v) for k, v in files.items()}


def run_index(env: Any, w: Writer, run: SiteRun, compares: list[dict[str, str]]) -> None:
    rel = run_page(run)
    s = run.stats
    fam = FAMILY["other"]
    fams = {family_of(x, run.declared_family) for x in run.suites}
    if len(fams) == 1:
        fam = fams.pop()
    w.text(rel, env.get_template("run.html").render(
        root=_root(rel), run=run, stats=s, grids=_grid(run), prov=_provenance(run), family=fam,
        family_href=family_page(fam), compares=compares, videos=len(run.videos), recordings=len(run.recordings),
        actions=len(run.actions)))


# ----------------------------------------------------------------------------- comparisons


def _outcomes(run: SiteRun) -> Outcomes:
    return {r.key: (bool(r.success and r.error is None), r.init_state_hash) for r in run.results}


def build_compare(env: Any, w: Writer, a: SiteRun, b: SiteRun) -> None:
    rel = compare_page(a, b)
    oa, ob = _outcomes(a), _outcomes(b)
    keys = sorted(oa)
    c = Comparison(a.info.run_id, b.info.run_id, paired_counts(oa, ob, keys))
    total = c.overall
    lo, hi = total.ci
    ra, rb = a.by_key, b.by_key
    disagree = []
    for key in keys:
        if oa[key][0] == ob[key][0]:
            continue
        side = []
        for run, r in ((a, ra[key]), (b, rb[key])):
            v = run.videos.get(key)
            side.append({"outcome": outcome(r), "symbol": SYMBOL[outcome(r)], "href": episode_page(run, key),
                         "video": media_path(run, key, v) if v is not None else ""})
        disagree.append({"suite": key[0], "task": key[1], "trial": key[2], "a": side[0], "b": side[1]})
    w.text(rel, env.get_template("compare.html").render(
        root=_root(rel), a=a, b=b, total=total, ci=(lo, hi), p=total.p_value,
        per_task=to_html(comparison_table(c)), summary=to_html(comparison_summary(c)), disagree=disagree,
        a_href=run_page(a), b_href=run_page(b),
        ci_a=wilson_interval(total.both + total.only_a, total.n), ci_b=wilson_interval(total.both + total.only_b,
                                                                                        total.n)))


# ----------------------------------------------------------------------------- pages over all runs


def _svg(fig: Any, w: Writer, rel: str) -> str:
    import matplotlib.pyplot as plt

    path = w.out / rel
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fig.savefig(path, format="svg")
    except OSError as exc:
        raise ReportError(f"cannot write {path}: {exc.strerror or exc}") from exc
    finally:
        plt.close(fig)
    w.written.add(rel)
    return rel


def _family_tables(runs: list[SiteRun], reference_dir: Path | None) -> dict[str, list[str]]:
    """The paper-layout tables of the clean runs (:func:`gdbench.report.layouts.paper_tables`), as HTML, per
    family: the LIBERO tables, LIBERO-PRO's, the group tables (with published rows apart) and per-task tables."""
    clean = [r.run for r in runs if not r.info.perturbations]
    agg = aggregate(episodes_of(clean))
    out: dict[str, list[str]] = {f.key: [] for f in FAMILIES}
    declared = {s: r.declared_family for r in runs for s in r.suites}
    for t in paper_tables(agg, protocols_of(clean), reference_dir):
        if t.name == "libero":
            fam = "official_libero"
        elif t.name == "libero_procedural":
            fam = "procedural_libero"
        elif t.name == "libero_pro":
            fam = "libero_pro"
        else:
            suite = t.name.removeprefix("tasks_").removesuffix("_reported").removesuffix("_groups")
            fam = family_of(suite, declared.get(suite, "")).key
        out[fam].append(to_html(t, ci=True))
    return out


def _robustness(w: Writer, runs: list[SiteRun], order: dict[str, list[str]] | None,
                reference_dir: Path | None) -> dict[str, Any]:
    from gdbench.report.robustness import reference_tables, robustness, robustness_table

    ctx: dict[str, Any] = {"tables": [], "heatmap": "", "error": "", "published": [], "runs": []}
    perturbed = [r for r in runs if r.info.perturbations]
    ctx["runs"] = perturbed
    if perturbed:
        try:
            rob = robustness([r.run for r in runs], order)
        except ReportError as exc:
            ctx["error"] = str(exc)
        else:
            if rob.results:
                ctx["tables"].append(to_html(robustness_table(rob)))
                from gdbench.report.robustness_plot import heatmap_figure

                ctx["heatmap"] = _svg(heatmap_figure(rob, order), w, "plots/robustness_heatmap.svg")
    ctx["published"] = [to_html(t) for t in reference_tables(reference_dir)]
    return ctx


def _ablations(w: Writer, runs: list[SiteRun], specs: Sequence[AblationSpec | str],
               reference_dir: Path | None) -> dict[str, Any]:
    from gdbench.report.ablation import grid
    from gdbench.report.latency import latency_figure, latency_points
    from gdbench.report.layouts import grid_table, grid_tests_table

    ids = {r.info.run_id for r in runs} | {r.info.run_dir.name for r in runs}
    episodes = episodes_of([r.run for r in runs])
    grids = []
    notes = [s for s in specs if isinstance(s, str)]
    for spec in specs:
        if isinstance(spec, str):
            continue
        mine = [i for i in spec.run_ids() if i in ids]
        if not mine:
            continue
        g = grid(spec, episodes, reference_dir)
        tests = grid_tests_table(g)
        grids.append({"name": spec.name, "description": spec.description, "runs": len(mine),
                      "of": len(spec.run_ids()), "table": to_html(grid_table(g)),
                      "tests": to_html(tests) if tests is not None else ""})
    pages = {r.info.run_id: run_page(r) for r in runs}
    # a run with no episode yet (just started) has no point to draw
    points = [p for p in (latency_points([r.info.run_dir for r in runs]) if runs else []) if p.trials]
    figure = _svg(latency_figure(points), w, "plots/latency.svg") if points else ""
    rows = [{"group": p.group, "execution": p.execution, "model": p.model, "rate": p.successes / p.trials
             if p.trials else None, "ci": p.interval, "trials": p.trials, "delta": p.delta, "p": p.p,
             "run": p.run_id, "href": pages.get(p.run_id, "")} for p in points]
    return {"grids": grids, "notes": notes, "latency": rows, "latency_svg": figure}


def _mtime(path: str) -> int:
    try:
        return os.stat(path).st_mtime_ns
    except OSError:
        return 0


def _board(rows: list[BoardRow]) -> dict[str, Any]:
    return {"rows": rows, "suites": sorted({(r.suite, r.suite_title) for r in rows}),
            "policies": sorted({r.policy for r in rows})}


# ----------------------------------------------------------------------------- the build


@dataclass
class SiteReport:
    """What a build did."""

    out: Path
    runs: int
    episodes: int
    rebuilt: list[str]  # run ids whose episode pages were written
    kept: list[str]  # run ids left as they were
    pages: int  # HTML pages written
    removed: int
    seconds: float
    unchanged: bool = False  # nothing changed: no page was written

    @property
    def text(self) -> str:
        if self.unchanged:
            return (f"site {self.out}: nothing changed ({count(self.runs, 'run')}, {count(self.episodes, 'episode')}); "
                    f"open {self.out / 'index.html'}\n")
        return (f"site {self.out}: {count(self.runs, 'run')}, {count(self.episodes, 'episode')}; "
                f"{len(self.rebuilt)} run(s) built, {len(self.kept)} unchanged, {count(self.pages, 'page')} written"
                + (f", {self.removed} old file(s) removed" if self.removed else "")
                + f" in {self.seconds:.1f} s; open {self.out / 'index.html'}\n")


def build_site(run_dirs: list[Path], out: Path, reference_dir: Path | None = None,
               order: dict[str, list[str]] | None = None, ablation_specs: Sequence[AblationSpec | str] = (),
               full: bool = False, workers: int | None = None) -> SiteReport:
    """Write (or bring up to date) the site of the runs in ``run_dirs`` in ``out``.

    ``reference_dir``: published numbers (results/reference; None: none); ``order``: each perturbation
    axis's levels in the order to show them; ``ablation_specs``: the specs whose grids to show (those with
    runs among these), a text for a spec that could not be read (shown as a note); ``full``: rebuild every page whatever the manifest says; ``workers``: processes that
    write episode pages (default: one per core; 1: this process only)."""
    start = time.perf_counter()
    out = Path(out)
    manifest = _read_manifest(out)  # refuses a folder that is not a site
    builder = builder_hash()
    runs = read_runs(run_dirs)
    pairs = compare_pairs(runs)
    compares: dict[str, list[dict[str, str]]] = {r.slug: [] for r in runs}
    for a, b in pairs:
        compares[a.slug].append({"href": compare_page(a, b), "other": b.info.run_id, "label": b.label})
        compares[b.slug].append({"href": compare_page(a, b), "other": a.info.run_id, "label": a.label})
    refs = [str(p) for p in sorted(reference_dir.glob("*.csv"))] if reference_dir is not None and \
        reference_dir.is_dir() else []
    inputs = {"builder": builder, "runs": {r.slug: r.fingerprint(builder) for r in runs},
              "compares": compares, "references": [(p, os.stat(p).st_mtime_ns) for p in refs],
              "specs": [s if isinstance(s, str) else [s.path, _mtime(s.path)] for s in ablation_specs]}
    inputs = json.loads(json.dumps(inputs))  # as the manifest holds it (lists, not tuples)
    episodes = sum(len(r.results) for r in runs)
    if not full and manifest.get("inputs") == inputs and (out / "index.html").is_file() and all((out / f).exists() for f in manifest.get("files", [])[:50]):
        return SiteReport(out, len(runs), episodes, [], [r.info.run_id for r in runs], 0, 0,
                          time.perf_counter() - start, unchanged=True)

    env = _environment()
    w = Writer(out)
    same_code = manifest.get("builder") == builder and not full
    old_runs: dict[str, Any] = manifest.get("runs", {}) if same_code else {}
    rebuilt, kept = [], []
    run_files: dict[str, dict[str, Any]] = {}
    todo = []
    for run in runs:
        prev = old_runs.get(run.slug)
        if prev and prev.get("fingerprint") == inputs["runs"][run.slug] and \
                all((out / f).exists() for f in prev.get("files", [])[:20]):
            w.keep(prev["files"])
            kept.append(run.info.run_id)
        else:
            todo.append(run)
            rebuilt.append(run.info.run_id)
    built = build_runs(env, w, todo, workers if workers is not None else os.cpu_count() or 1)
    for run in runs:
        fp = inputs["runs"][run.slug]
        prev = old_runs.get(run.slug)
        files = built[run.slug] if run.slug in built else prev["files"]
        index_rel = run_page(run)
        if run.info.run_id in kept and prev and prev.get("compares") == compares[run.slug] and \
                (out / index_rel).exists():
            w.keep([index_rel])
        else:
            run_index(env, w, run, compares[run.slug])
        run_files[run.slug] = {"fingerprint": fp, "files": files, "compares": compares[run.slug]}

    changed = set(rebuilt)
    old_compares = set(manifest.get("compare_pages", [])) if same_code else set()
    for a, b in pairs:
        rel = compare_page(a, b)
        if rel in old_compares and a.info.run_id not in changed and b.info.run_id not in changed and \
                (out / rel).exists():
            w.keep([rel])
        else:
            build_compare(env, w, a, b)

    boards = board_rows(runs)
    reported = reported_rows(reference_dir)
    tables = _family_tables(runs, reference_dir)
    present = [f for f in FAMILIES if boards.get(f.key)]
    nav = [{"href": family_page(f), "title": f.title} for f in present]
    for fam in present:
        rows = boards[fam.key] + (reported if fam.key == "official_libero" else [])
        rel = family_page(fam)
        w.text(rel, env.get_template("leaderboard.html").render(
            root="", family=fam, board=_board(rows), tables=tables.get(fam.key, []), nav=nav, page=rel,
            run_page=run_page))
    rob = _robustness(w, runs, order, reference_dir)
    rob["pro_href"] = family_page(FAMILY["libero_pro"]) if boards.get("libero_pro") else ""
    w.text("robustness.html", env.get_template("robustness.html").render(root="", nav=nav, page="robustness.html",
                                                                         run_page=run_page, **rob))
    abl = _ablations(w, runs, ablation_specs, reference_dir)
    w.text("ablations.html", env.get_template("ablations.html").render(root="", nav=nav, page="ablations.html",
                                                                       **abl))
    summary = [{"family": f, "href": family_page(f), "runs": len({r.run.slug for r in boards[f.key] if r.run}),
                "episodes": sum(r.trials or 0 for r in boards[f.key])} for f in present]
    w.text("index.html", env.get_template("index.html").render(
        root="", nav=nav, page="index.html", summary=summary, runs=list(reversed(runs)), pairs=[
            {"href": compare_page(a, b), "a": a, "b": b} for a, b in pairs], run_page=run_page,
        family_of=family_of, episodes=episodes, robustness=bool(rob["runs"]), ablations=bool(abl["grids"]
                                                                                             or abl["latency"])))
    for name in ("site.css", "site.js"):
        w.text(f"assets/{name}", (HERE / "static" / name).read_text(encoding="utf-8"))

    removed = _prune(out, set(manifest.get("files", [])), w.written | {MANIFEST})
    new_manifest = {"builder": builder, "inputs": inputs, "runs": run_files,
                    "compare_pages": [compare_page(a, b) for a, b in pairs], "files": sorted(w.written)}
    w.text(MANIFEST, json.dumps(new_manifest) + "\n")
    return SiteReport(out, len(runs), episodes, rebuilt, kept, w.pages, removed, time.perf_counter() - start)
