"""Build time of the results site (`gdbench report site`) over many synthetic episodes.

Writes synthetic run folders (real RunStore files: run.json, episodes.jsonl and each episode's actions,
220 x 7 float64 as `gdbench run` keeps them; outcomes drawn from a seeded generator), then times:

1. the first build of the site (every page);
2. a rebuild with nothing changed;
3. a rebuild after one more run was added (only that run's pages, the comparisons and the pages over all runs);
4. with --browser: the time Chromium (Debian's, through Playwright) takes to open the largest pages.

    .venv/bin/python bench/bench_site.py                 # 10,000 episodes: 10 runs x 20 tasks x 50 trials
    .venv/bin/python bench/bench_site.py --runs 4 --tasks 5 --trials 10 --browser

The numbers are printed, never asserted (the machine may be loaded).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from gdbench.protocol.config import RunConfig, SuiteProtocol
from gdbench.protocol.results import EpisodeError, EpisodeResult
from gdbench.protocol.store import RunStore
from gdbench.report.site.build import build_site

# (suite, policy labels): official and procedural suites, as a results folder holds them
PLAN = [("official_libero_spatial", "pi05"), ("official_libero_spatial", "gaussiandream"),
        ("libero_spatial", "scripted"), ("libero_spatial", "random"), ("robocasa_h50", "scripted")]


def make_run(root: Path, run_id: str, suite: str, policy: str, tasks: int, trials: int, rate: float,
             seed: int, steps: int = 220) -> int:
    rng = np.random.default_rng(seed)
    names = tuple(f"task_{i:02d}" for i in range(tasks))
    cfg = RunConfig(suite=suite, suite_version="1", tasks=names, trials=trials, policy=policy, policy_card=policy,
                    policy_adapter="random", policy_params={}, policy_seed=0, workers=1, settle_steps=10,
                    max_steps=dict.fromkeys(names, steps), batch=1, observation={},
                    protocol=SuiteProtocol(50, names, (), {}))
    store = RunStore.create(root, run_id, dataclasses.replace(cfg).to_json(), versions={}, git_rev=None, machine={})
    for ti, task in enumerate(names):
        for trial in range(trials):
            u = rng.random()
            err = EpisodeError("PolicyError", "the policy server closed the connection", "policy") if u > 0.99 else None
            n = int(rng.integers(60, steps))
            actions = np.clip(rng.normal(0, 0.4, (n, 7)).cumsum(0) * 0.1, -1, 1)
            actions[:, 6] = np.where(np.arange(n) > n // 2, 1.0, -1.0)
            store.save_actions(dataclasses.replace(_episode(suite, task, trial, policy, u < rate and err is None, n,
                                                            err, ti), actions=actions))
            store.append(_episode(suite, task, trial, policy, u < rate and err is None, n, err, ti))
    return tasks * trials


def _episode(suite: str, task: str, trial: int, policy: str, success: bool, steps: int, err: EpisodeError | None,
             ti: int) -> EpisodeResult:
    return EpisodeResult(suite, "1", task, trial, seed=1000 * ti + trial, init_state_hash=f"{ti:04x}{trial:012x}",
                         policy=policy, policy_seed=0, success=success, steps=steps,
                         subgoals={"On(a, b)": success}, subgoals_ever={"On(a, b)": success or trial % 2 == 0},
                         wall_time_s=1.0, policy_time_s=0.1, policy_calls=steps, error=err,
                         instruction=f"do {task}", query_ms=tuple(float(x) for x in range(1, 20)))


def open_pages(site: Path, pages: list[str]) -> list[tuple[str, float]]:
    from playwright.sync_api import sync_playwright

    out = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=shutil.which("chromium"), headless=True)
        page = browser.new_page()
        blank = site.parent / "blank.html"  # the machine's floor: a page with nothing on it
        blank.write_text("<!DOCTYPE html><title>blank</title><p>blank</p>\n")
        for rel in ["../blank.html", *pages]:
            t = time.perf_counter()
            page.goto((site / rel).as_uri(), wait_until="load")
            out.append((rel, time.perf_counter() - t))
        browser.close()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--tasks", type=int, default=20)
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--browser", action="store_true", help="also time opening pages in headless Chromium")
    ap.add_argument("--workers", type=int, help="processes writing episode pages (default: one per core)")
    ap.add_argument("--keep", type=Path, help="write the runs and the site here (kept) instead of a temp folder")
    args = ap.parse_args()
    tmp = args.keep or Path(tempfile.mkdtemp(prefix="gdbench-bench-site-"))
    results, site = tmp / "results", tmp / "site"
    names = [(f"bench-{i:02d}-{PLAN[i % len(PLAN)][0]}-{PLAN[i % len(PLAN)][1]}", *PLAN[i % len(PLAN)])
             for i in range(args.runs + 1)]  # the last one is added after the first build
    t = time.perf_counter()
    episodes = 0
    for i, (run_id, suite, policy) in enumerate(names):
        if (results / "runs" / run_id).is_dir():  # --keep: runs of an earlier call are used again
            if i == args.runs:
                shutil.rmtree(results / "runs" / run_id)
            else:
                episodes += args.tasks * args.trials
            continue
        if i < args.runs:
            episodes += make_run(results, run_id, suite, policy, args.tasks, args.trials,
                                 rate=0.3 + 0.6 * ((i * 37) % 10) / 10, seed=i)
    print(f"{args.runs} runs, {episodes} episodes (with actions) ready in {time.perf_counter() - t:.1f} s -> {results}")
    shutil.rmtree(site, ignore_errors=True)

    def cpu_s() -> float:  # this process's and its finished children's (the forked page writers')
        own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
        return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime

    def timed(label: str) -> None:
        cpu = cpu_s()
        rep = build_site(sorted(p for p in (results / "runs").iterdir()), site, workers=args.workers)
        cpu = cpu_s() - cpu
        what = "nothing changed" if rep.unchanged else \
            f"{rep.pages} pages, {len(rep.rebuilt)} run(s) built, {len(rep.kept)} kept"
        print(f"{label:24s} {rep.seconds:6.2f} s wall, {cpu:6.2f} s CPU  ({rep.episodes} episodes; {what})")

    print(f"load average before the build: {', '.join(f'{x:.1f}' for x in os.getloadavg())} "
          f"on {os.cpu_count()} cores; page writers: {args.workers or os.cpu_count()}")

    timed("first build:")
    timed("rebuild, nothing new:")
    run_id, suite, policy = names[-1]
    make_run(results, run_id, suite, policy, args.tasks, args.trials, 0.5, seed=args.runs)
    timed("rebuild, one run added:")
    size = sum(p.stat().st_size for p in site.rglob("*") if p.is_file())
    print(f"site: {sum(1 for _ in site.rglob('*.html'))} pages, {size / 1e6:.1f} MB")
    if args.browser:
        if shutil.which("chromium") is None:
            print("no chromium on PATH: page times skipped")
        else:
            first = min((site / "runs").iterdir()).name
            pages = ["index.html", "leaderboard-official_libero.html", f"runs/{first}/index.html",
                     f"runs/{first}/episodes/{PLAN[0][0]}/task_00/000.html"]
            pages += [str(p.relative_to(site)) for p in sorted((site / "compare").glob("*.html"))[:1]]
            for rel, s in open_pages(site, pages):
                print(f"open {rel}: {s * 1000:.0f} ms")
    if args.keep is None:
        shutil.rmtree(tmp)
    return 0


if __name__ == "__main__":
    sys.exit(main())
