"""`gdbench report site`: the static results site, its files, its incremental rebuild, every link in it, and
the pages in a real browser (Debian's Chromium, headless, through Playwright).

The fast tests build the site from synthetic run folders (real RunStore files; each failed episode's video
written by gdbench's own H.264 writer, :func:`gdbench.record.video.write_mp4`); the slow test builds it from
real `gdbench run` runs with videos and rerun recordings.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

import numpy as np
import pytest

from gdbench.errors import ReportError
from gdbench.paths import REPO_DIR, episode_video_path
from gdbench.protocol.results import EpisodeError, EpisodeResult
from gdbench.protocol.store import RunStore
from gdbench.report.site.build import MANIFEST, build_site
from gdbench.report.stats import mcnemar_exact
from tests.synthetic_runs import make_synthetic_run

PROTO = {"trials": 50, "tasks": ["t1", "t2"]}
CHROMIUM = shutil.which("chromium")


def _ep(suite: str, task: str, trial: int, success: bool, policy: str, error: bool = False,
        steps: int = 40) -> EpisodeResult:
    err = EpisodeError("PolicyError", f"server closed on {task} #{trial}", "policy", "Traceback: ...") if error else None
    return EpisodeResult(suite, "1", task, trial, seed=100 + trial, init_state_hash=f"{task}-{trial:03d}",
                         policy=policy, policy_seed=0, success=success and not error, steps=steps,
                         subgoals={"On(bowl, plate)": success}, subgoals_ever={"On(bowl, plate)": True},
                         instruction=f"put the bowl on the plate ({task})", error=err)


def _video(run_dir: Path, r: EpisodeResult) -> Path:
    """A real H.264 mp4 of the episode, written as the video recorder writes them (2 s at 10 fps)."""
    from gdbench.record.video import compose_frame, outcome_name, write_mp4

    frames = []
    for i in range(20):
        view = np.zeros((128, 128, 3), dtype=np.uint8)
        view[:, :, 0] = (i * 12) % 255
        view[32:96, (i * 4) % 96:(i * 4) % 96 + 32, 1] = 255
        frames.append(compose_frame({"agentview_image": view, "robot0_eye_in_hand_image": view[::-1]}, r.instruction, f"step {2 * i}",
                                    outcome_name(r).upper() if i == 19 else ""))
    path = episode_video_path(run_dir, r.suite, r.task, r.trial, outcome_name(r))
    path.parent.mkdir(parents=True, exist_ok=True)
    write_mp4(path, frames, 10.0)
    return path


def _actions(run_dir: Path, episodes: list[EpisodeResult]) -> None:
    store = RunStore.open(run_dir)
    rng = np.random.default_rng(0)
    for e in episodes:
        a = np.clip(rng.normal(0, 0.3, (e.steps, 7)).cumsum(0) * 0.1, -1, 1)
        a[:, 6] = np.where(np.arange(e.steps) > e.steps // 2, 1.0, -1.0)
        store.save_actions(dataclasses.replace(e, actions=a))


def _outcomes_alpha() -> list[EpisodeResult]:
    # t1: S S F, t2: F E S
    return [_ep("libero_spatial", "t1", 0, True, "alpha"), _ep("libero_spatial", "t1", 1, True, "alpha"),
            _ep("libero_spatial", "t1", 2, False, "alpha"), _ep("libero_spatial", "t2", 0, False, "alpha"),
            _ep("libero_spatial", "t2", 1, False, "alpha", error=True), _ep("libero_spatial", "t2", 2, True, "alpha")]


def _outcomes_beta() -> list[EpisodeResult]:
    # t1: S F S, t2: S S S  -> both 2, only A 1 (t1#1), only B 3 (t1#2, t2#0, t2#1), neither 0
    return [_ep("libero_spatial", t, i, not (t == "t1" and i == 1), "beta") for t in ("t1", "t2") for i in range(3)]


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("site_results")
    alpha = _outcomes_alpha()
    a = make_synthetic_run(root, "run-alpha", "alpha", "libero_spatial", alpha, PROTO)
    _actions(a, alpha[:4])  # the last two episodes kept no actions
    for r in alpha:
        if not r.success:
            _video(a, r)
    beta = _outcomes_beta()
    b = make_synthetic_run(root, "run-beta", "beta", "libero_spatial", beta, PROTO)
    for r in beta:
        _video(b, r)
    official = [_ep("official_libero_spatial", "t1", i, i % 3 != 0, "pi05") for i in range(6)]
    make_synthetic_run(root, "run-official", "pi05", "official_libero_spatial", official, {"trials": 50, "tasks": ["t1"]})
    mw = [_ep("metaworld_mt10", "reach", i, i != 1, "expert") for i in range(4)]
    m = make_synthetic_run(root, "run-metaworld", "expert", "metaworld_mt10", mw, {"trials": 50, "tasks": ["reach"]})
    (m / "sources").mkdir(exist_ok=True)  # as `gdbench run` keeps it: the suite file the run started from
    shutil.copy(REPO_DIR / "suites" / "metaworld_mt10.toml", m / "sources" / "suite.toml")
    groups = {"trials": 50, "tasks": ["pick", "door"], "groups": ["Pick&Place", "Doors/Drawers", "Others"],
              "task_groups": {"pick": "Pick&Place", "door": "Doors/Drawers"}}
    kitchen = [_ep("robocasa_h50", t, i, i == 0, "scripted") for t in ("pick", "door") for i in range(2)]
    make_synthetic_run(root, "run-kitchen", "scripted", "robocasa_h50", kitchen, groups)
    pert = [dataclasses.replace(e, perturbations=("camera=small",), success=e.success and e.trial != 0)
            for e in alpha]
    make_synthetic_run(root, "run-alpha-camera", "alpha", "libero_spatial", pert, PROTO,
                       perturbations=("camera=small",))
    return root


def _build(results: Path, out: Path, **kw) -> object:
    from gdbench.paths import reference_dir

    runs = sorted(p for p in (results / "runs").iterdir() if (p / "run.json").is_file())
    return build_site(runs, out, reference_dir(), {"camera": ["small", "medium", "large"]}, **kw)


@pytest.fixture(scope="module")
def site(results: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("site") / "site"
    _build(results, out)
    return out


def _text(p: Path) -> str:
    return p.read_text(encoding="utf-8")


# ----------------------------------------------------------------------------- files


def test_pages_of_every_kind(site: Path) -> None:
    for rel in ("index.html", "leaderboard-official_libero.html", "leaderboard-procedural_libero.html",
                "leaderboard-metaworld.html", "robustness.html", "ablations.html", "assets/site.js",
                "assets/site.css", "runs/run-alpha/index.html", "compare/run-alpha__run-beta.html", MANIFEST):
        assert (site / rel).is_file(), rel
    # one page per episode; the failed episodes' videos in the site, linked to the run's own file
    assert len(list((site / "runs" / "run-alpha" / "episodes").rglob("*.html"))) == 6
    video = site / "runs/run-alpha/media/libero_spatial/t1/trial_002_failure.mp4"
    assert video.is_file() and video.read_bytes()[4:8] == b"ftyp"
    # a leaderboard of a benchmark that has no run is not written
    assert not (site / "leaderboard-libero_pro.html").exists()


def test_leaderboards_keep_benchmarks_apart(site: Path) -> None:
    official = _text(site / "leaderboard-official_libero.html")
    procedural = _text(site / "leaderboard-procedural_libero.html")
    # the paper's rows beside the official suite, marked as reported
    assert 'data-kind="reported"' in official and "pi0.5 (reported)" in official
    assert re.search(r'<tr data-suite="official_libero_spatial" data-policy="pi05" data-kind="measured"', official)
    # never beside the procedural scenes, whose page says they are not comparable; no procedural run officially
    assert "(reported)" not in procedural and "not comparable with published LIBERO numbers" in procedural
    assert "run-alpha" in procedural and "run-alpha" not in official and "run-official" not in procedural
    # the measured row: 4 of 6 with its Wilson interval, marked as fewer trials than the protocol
    assert "4/6" in official and "66.7" in official and "[30.0, 90.3]" in official and "†" in official
    # Meta-World found by the family its suite file declares
    assert "run-metaworld" in _text(site / "leaderboard-metaworld.html")
    # the procedural kitchens: the paper's Human-50 rows only in a table of their own, never a leaderboard row
    kitchens = _text(site / "leaderboard-kitchens.html")
    board, _, tables = kitchens.partition("In the paper's layout")
    assert "run-kitchen" in board and 'data-kind="reported"' not in board and "pi0.5 (reported)" not in board
    assert "Published RoboCasa results on RoboCasa&#x27;s own scenes" in tables and "pi0.5 (reported)" in tables
    assert "not comparable with published RoboCasa numbers" in kitchens


def test_run_grid_and_episode_pages(site: Path) -> None:
    run = _text(site / "runs/run-alpha/index.html")
    cells = re.findall(r'<a class="cell (\w+)" href="([^"]+)"[^>]*>(.)</a>', run)
    assert [(c, s) for c, _, s in cells] == [("success", "✓"), ("success", "✓"), ("failure", "✗"),
                                             ("failure", "✗"), ("error", "!"), ("success", "✓")]
    assert cells[2][1] == "../../runs/run-alpha/episodes/libero_spatial/t1/002.html"
    assert "policy_params" in run and "<dt>policy_card</dt>" in run and "git revision" in run  # provenance
    failed = _text(site / "runs/run-alpha/episodes/libero_spatial/t1/002.html")
    assert 'preload="none"' in failed and "trial_002_failure.mp4" in failed
    assert "t1-002" in failed and "<code>102</code>" in failed  # init-state hash and seed
    assert "<polyline" in failed and "gripper" in failed  # the actions plot
    assert "gdbench replay" in failed and "--trial 2" in failed  # how to make its recording
    err = _text(site / "runs/run-alpha/episodes/libero_spatial/t2/001.html")
    assert "PolicyError" in err and "server closed on t2 #1" in err and "not kept" in err
    assert 'class="badge error"' in err


def test_compare_page_pairs_the_trials(site: Path) -> None:
    page = _text(site / "compare/run-alpha__run-beta.html")
    assert "both: 2" in page and "only A: 1" in page and "only B: 3" in page and "neither: 0" in page
    p = re.search(r"<span data-p>([^<]+)</span>", page).group(1)
    assert float(p) == pytest.approx(mcnemar_exact(1, 3), rel=1e-3)
    # the disagreeing trials, both videos side by side where the runs have them
    rows = re.findall(r"<tr><td>(t\d)</td><td>(\d)</td>", page)
    assert rows == [("t1", "1"), ("t1", "2"), ("t2", "0"), ("t2", "1")]
    assert page.count("<video") == 4 + 3  # beta has every video, alpha its failures' (t1#1 succeeded in alpha)
    # runs of other trials are not paired
    assert not any("run-official" in p.name for p in (site / "compare").iterdir())


def test_robustness_page(site: Path) -> None:
    page = _text(site / "robustness.html")
    assert "camera=small" in page and 'src="plots/robustness_heatmap.svg"' in page
    assert (site / "plots/robustness_heatmap.svg").read_text().lstrip().startswith("<?xml")
    assert "LIBERO-PRO" in page  # the published numbers of other benchmarks, apart


# ----------------------------------------------------------------------------- rebuilds


def _mtimes(site: Path) -> dict[str, int]:
    return {str(p.relative_to(site)): p.stat().st_mtime_ns for p in site.rglob("*") if p.is_file()}


def test_incremental_rebuild(results: Path, tmp_path: Path) -> None:
    work = tmp_path / "results"
    shutil.copytree(results, work)
    out = tmp_path / "site"
    first = _build(work, out)
    assert sorted(first.rebuilt) == ["run-alpha", "run-alpha-camera", "run-beta", "run-kitchen", "run-metaworld",
                                     "run-official"]
    before = _mtimes(out)
    again = _build(work, out)
    assert again.unchanged and _mtimes(out) == before

    # a new run: only its pages are made; the others' episode pages stay as they were
    make_synthetic_run(work, "run-gamma", "gamma", "libero_spatial",
                       [dataclasses.replace(e, policy="gamma") for e in _outcomes_beta()], PROTO)
    third = _build(work, out)
    assert third.rebuilt == ["run-gamma"] and len(third.kept) == 6
    after = _mtimes(out)
    alpha_eps = [k for k in before if k.startswith("runs/run-alpha/episodes/")]
    assert alpha_eps and all(after[k] == before[k] for k in alpha_eps)
    assert (out / "compare/run-alpha__run-gamma.html").is_file()
    assert "run-gamma" in _text(out / "leaderboard-procedural_libero.html")

    # an episode appended to a run: that run is rebuilt; its pairs with the others (other trials now) are gone
    store = RunStore.open(work / "runs" / "run-alpha")
    store.append(_ep("libero_spatial", "t1", 3, True, "alpha"))
    store.release()
    fourth = _build(work, out)
    assert fourth.rebuilt == ["run-alpha"]
    assert (out / "runs/run-alpha/episodes/libero_spatial/t1/003.html").is_file()
    assert not (out / "compare/run-alpha__run-beta.html").exists() and (out / "compare/run-beta__run-gamma.html").exists()

    # a run removed from the results: its pages are removed
    shutil.rmtree(work / "runs" / "run-metaworld")
    fifth = _build(work, out)
    assert not (out / "runs/run-metaworld").exists() and not (out / "leaderboard-metaworld.html").exists()
    assert fifth.removed > 0

    # --full rewrites everything
    full = _build(work, out, full=True)
    assert len(full.rebuilt) == 6


def test_forked_workers_write_the_same_site(results: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from gdbench.report.site import build

    serial = _build(results, tmp_path / "serial", workers=1)
    monkeypatch.setattr(build, "PARALLEL_FROM", 1)
    monkeypatch.setattr(build, "CHUNK", 4)  # jobs that split runs: previous / next links across their edges
    forked = _build(results, tmp_path / "forked", workers=2)
    assert forked.pages == serial.pages

    def pages(site: Path) -> dict[str, str]:
        return {str(p.relative_to(site)): p.read_text() for p in site.rglob("*.html")}

    a, b = pages(tmp_path / "serial"), pages(tmp_path / "forked")
    assert a.keys() == b.keys()
    # the same pages; the manifests list the same files
    assert [k for k in a if a[k] != b[k]] == []
    ma, mb = (json.loads((tmp_path / d / MANIFEST).read_text()) for d in ("serial", "forked"))
    assert ma["files"] == mb["files"] and ma["runs"] == mb["runs"]


def test_latency_curves_and_a_run_just_started(tmp_path: Path) -> None:
    """Runs at latency 0 and 50 ms (hold) on the same trials make a curve on the ablations page; a run that has
    no episode yet (just started) has no point on it, and the site is built all the same."""
    from gdbench.protocol.latency import Latency

    root = tmp_path / "results"
    eps = [_ep("libero_spatial", "t1", i, True, "p") for i in range(4)]
    make_synthetic_run(root, "run-sync", "p", "libero_spatial", eps, PROTO)
    make_synthetic_run(root, "run-hold", "p", "libero_spatial", [dataclasses.replace(e, success=e.trial < 2)
                                                                  for e in eps], PROTO,
                       latency=Latency("50", "hold"))
    make_synthetic_run(root, "run-hold-100", "p", "libero_spatial", [], PROTO, tasks=("t1",), trials=4,
                       latency=Latency("100", "hold"))
    _build(root, tmp_path / "site")
    page = _text(tmp_path / "site" / "ablations.html")
    assert 'src="plots/latency.svg"' in page and (tmp_path / "site/plots/latency.svg").is_file()
    assert "run-hold</a>" in page and "50 ms" in page and "-50.0 [" in page  # paired with latency 0: 2 of 4 lost
    assert "100 ms" not in page


def test_refuses_a_folder_that_is_not_a_site(results: Path, tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(ReportError, match="not a site gdbench built"):
        _build(results, tmp_path)
    assert (tmp_path / "notes.txt").read_text() == "mine"


# ----------------------------------------------------------------------------- links


class _Links(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.links: list[tuple[str, str]] = []  # (attribute, value)

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for k, v in attrs:
            if k in ("href", "src") and v is not None:
                self.links.append((f"{tag}.{k}", v))


def crawl(site: Path) -> tuple[int, list[str]]:
    """Every href and src of every page: a relative one must name a file in the site; nothing is loaded from a
    network (an absolute URL appears only as a plain link); returns the pages and the broken links."""
    broken = []
    pages = sorted(site.rglob("*.html"))
    for page in pages:
        parser = _Links()
        parser.feed(page.read_text(encoding="utf-8"))
        for what, link in parser.links:
            parts = urlsplit(link)
            if parts.scheme in ("http", "https") or link.startswith("//"):
                if what != "a.href":
                    broken.append(f"{page.relative_to(site)}: {what} loads {link} from a network")
                continue
            if parts.scheme == "data" or (not parts.path and parts.fragment):
                continue
            target = (page.parent / unquote(parts.path)).resolve()
            if not target.is_file() or site.resolve() not in target.parents:
                broken.append(f"{page.relative_to(site)}: {what}={link}")
    return len(pages), broken


def test_no_broken_links(site: Path) -> None:
    pages, broken = crawl(site)
    assert pages > 20 and broken == []


# ----------------------------------------------------------------------------- a real browser


def _browser_check(site: Path, run: str, base: str = "") -> None:
    """Open the site in headless Chromium (from file://, or from ``base``, a server's URL): sort and filter the
    leaderboard, open a run, click a failed cell, play its video, open a comparison; no console errors on any
    page."""
    from playwright.sync_api import sync_playwright

    index = f"{base}/index.html" if base else (site / "index.html").as_uri()

    errors: list[str] = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True)
        page = browser.new_page()
        page.on("console", lambda m: errors.append(f"{page.url}: {m.text}") if m.type == "error" else None)
        page.on("pageerror", lambda e: errors.append(f"{page.url}: {e}"))
        page.goto(index)
        page.click("a[href='leaderboard-procedural_libero.html']")
        assert page.url.endswith("leaderboard-procedural_libero.html")

        def rates() -> list[float]:
            return [float(v) for v in page.eval_on_selector_all(
                "#board tbody tr:not([hidden]) td:nth-child(3)", "els => els.map(e => e.dataset.v)")]

        page.click("#board thead th:nth-child(3)")  # Success %: descending first
        assert page.get_attribute("#board thead th:nth-child(3)", "aria-sort") == "descending"
        shown = rates()
        assert len(shown) >= 2 and shown == sorted(shown, reverse=True)
        page.click("#board thead th:nth-child(3)")
        assert rates() == sorted(shown)
        policies = page.eval_on_selector_all("#board tbody tr", "els => els.map(e => e.dataset.policy)")
        target = min(policies)
        page.select_option(".filters select[data-col=policy]", target)
        visible = page.eval_on_selector_all("#board tbody tr:not([hidden])", "els => els.map(e => e.dataset.policy)")
        assert visible and set(visible) == {target} and len(visible) < len(policies)
        page.select_option(".filters select[data-col=policy]", "")

        page.click(f"#board a[href='runs/{run}/index.html']")
        assert page.url.endswith(f"runs/{run}/index.html")
        failed = page.locator("a.cell.failure")
        assert failed.count() >= 1
        failed.first.click()
        assert "/episodes/" in page.url and page.get_attribute(".badge", "data-outcome") == "failure"
        page.evaluate("document.getElementById('episode-video').muted = true")
        page.evaluate("document.getElementById('episode-video').play()")
        page.wait_for_function("document.getElementById('episode-video').readyState >= 3", timeout=60_000)
        t0 = page.evaluate("document.getElementById('episode-video').currentTime")
        page.wait_for_function(f"document.getElementById('episode-video').currentTime > {t0}", timeout=60_000)

        page.goto(index)
        page.click("a[href^='compare/'] >> nth=0")
        assert "/compare/" in page.url and page.locator("text=exact McNemar").count() == 1
        browser.close()
    assert errors == []


NO_CHROMIUM = "no chromium on PATH (`make setup` installs Debian's chromium)"


@pytest.mark.skipif(CHROMIUM is None, reason=NO_CHROMIUM)
def test_in_a_browser(site: Path) -> None:
    _browser_check(site, "run-alpha")


@pytest.mark.skipif(CHROMIUM is None, reason=NO_CHROMIUM)
def test_in_a_browser_from_a_web_server(site: Path) -> None:
    """The same pages served by Python's own server (`python -m http.server`: no range requests)."""
    import functools
    import threading
    from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer

    class Quiet(SimpleHTTPRequestHandler):
        def log_message(self, *args: object) -> None:
            pass

    server = ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(Quiet, directory=str(site)))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        _browser_check(site, "run-alpha", f"http://127.0.0.1:{server.server_address[1]}")
    finally:
        server.shutdown()
        server.server_close()


# ----------------------------------------------------------------------------- real runs


@pytest.mark.slow
def test_site_of_real_runs(tmp_path: Path) -> None:
    """Two real runs of the same trials (the scripted expert with every video and rerun recording, the noop
    policy with its failures' videos), the site built by the command, crawled and opened in a browser."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("GDBENCH_")}
    env.update(MUJOCO_GL="osmesa", PYOPENGL_PLATFORM="osmesa")
    cli = [sys.executable, "-m", "gdbench.cli"]
    results = tmp_path / "results"
    common = ["--suite", "libero_spatial", "--task", "table_center", "--trials", "2", "--workers", "1",
              "--out", str(results)]
    for extra in (["--policy", "scripted", "--video", "all", "--record", "rerun"],
                  ["--policy", "noop", "--video", "failures"]):
        p = subprocess.run([*cli, "run", *common, *extra], capture_output=True, text=True, env=env, timeout=1200,
                           check=False, cwd=REPO_DIR)
        assert p.returncode == 0, p.stdout + p.stderr
    out = tmp_path / "site"
    p = subprocess.run([*cli, "report", "site", "--runs", str(results), "--out", str(out)], capture_output=True,
                       text=True, env=env, timeout=600, check=False, cwd=REPO_DIR)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "2 runs, 4 episodes" in p.stdout
    runs = sorted(d.name for d in (results / "runs").iterdir())
    scripted = next(r for r in runs if "scripted" in r)
    noop = next(r for r in runs if "noop" in r)
    ep = _text(out / "runs" / scripted / "episodes/libero_spatial/table_center/000.html")
    rrd = results / "runs" / scripted / "recordings/libero_spatial/table_center/000.rrd"
    assert f"rerun {rrd.resolve()}" in ep and "trial_000_success.mp4" in ep and "<polyline" in ep
    assert (out / "runs" / scripted / "media/libero_spatial/table_center/000.rrd").stat().st_size == rrd.stat().st_size
    assert (out / "compare" / f"{scripted}__{noop}.html").is_file()
    manifest = json.loads(_text(out / MANIFEST))
    assert set(manifest["runs"]) == {scripted, noop}
    pages, broken = crawl(out)
    assert pages > 6 and broken == []
    p = subprocess.run([*cli, "report", "site", "--runs", str(results), "--out", str(out)], capture_output=True,
                       text=True, env=env, timeout=600, check=False, cwd=REPO_DIR)
    assert p.returncode == 0 and "nothing changed" in p.stdout, p.stdout + p.stderr
    if CHROMIUM is not None:
        _browser_check(out, noop)
