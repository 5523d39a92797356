"""Official LIBERO, LIBERO-PRO and gdbench's procedural stand-ins never share a table column: the
Table 1 layout holds official numbers only (beside the paper's rows), the procedural scenes have
their own table without published rows, the kitchens' published rows stand apart, and the
LIBERO-PRO robustness table computes rates, Wilson intervals and drops from known counts."""

from __future__ import annotations

import csv
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from synthetic_runs import make_synthetic_run

from gdbench.paths import REPO_DIR, reference_dir
from gdbench.protocol.results import EpisodeResult
from gdbench.report import benchmarks
from gdbench.report.aggregate import aggregate
from gdbench.report.benchmarks import (
    OFFICIAL_LIBERO,
    PROCEDURAL_LIBERO,
    pro_suite,
    suite_info,
    suite_order,
    table1_suites,
)
from gdbench.report.layouts import paper_tables
from gdbench.report.load import load_episodes, load_protocols
from gdbench.report.render import FORMATS, cell_text, to_csv, to_markdown
from gdbench.report.table import Table

OFFICIAL = ("official_libero_spatial", "official_libero_object", "official_libero_goal", "official_libero_10")
PROCEDURAL = ("libero_spatial", "libero_object", "libero_goal", "libero_long")
PROCEDURAL_NOTE = "not comparable with published LIBERO numbers"
TRIALS = 10  # one task of 10 trials per suite: the synthetic protocol asks exactly that


def ep(suite: str, task: str, trial: int, success: bool) -> EpisodeResult:
    return EpisodeResult(suite=suite, suite_version="1", task=task, trial=trial, seed=trial, init_state_hash="h",
                         policy="p", policy_seed=0, success=success, steps=10)


def run(root: Path, policy: str, suite: str, successes: int, tasks: tuple[str, ...] = ("t0",)) -> Path:
    """A run of ``policy`` on ``suite``: TRIALS trials per task, the first ``successes`` (over all) succeed."""
    eps = [ep(suite, t, i, j * TRIALS + i < successes) for j, t in enumerate(tasks) for i in range(TRIALS)]
    return make_synthetic_run(root, f"{policy}-{suite}", policy, suite, eps, {"trials": TRIALS, "tasks": list(tasks)})


KITCHEN_PROTOCOL = {"trials": 2, "tasks": ["a", "b", "c"], "groups": ["Pick&Place", "Doors/Drawers", "Others"],
                    "task_groups": {"a": "Pick&Place", "b": "Doors/Drawers", "c": "Others"}}


@pytest.fixture()
def mixed(tmp_path: Path) -> Path:
    """Policy P on the official suites (9, 8, 7, 6 of 10) AND on the procedural ones (3, 2, 1, 0 of 10),
    on LIBERO-PRO Spatial lan (6/10), Spatial swap (3/10), Object object (2/10); policy R on Goal task
    (5/10) only, without its clean suite; P on LIBERO-90 (2 tasks) and the procedural kitchens."""
    root = tmp_path / "results"
    for suite, k in zip(OFFICIAL, (9, 8, 7, 6), strict=True):
        run(root, "P", suite, k)
    for suite, k in zip(PROCEDURAL, (3, 2, 1, 0), strict=True):
        run(root, "P", suite, k)
    run(root, "P", pro_suite("spatial", "lan"), 6)
    run(root, "P", pro_suite("spatial", "swap"), 3)
    run(root, "P", pro_suite("object", "object"), 2)
    run(root, "R", pro_suite("goal", "task"), 5)
    run(root, "P", "official_libero_90", 11, tasks=("k0", "k1"))
    kitchen = [ep("robocasa_h50", t, i, i == 0 or t == "a") for t in "abc" for i in range(2)]
    make_synthetic_run(root, "P-kitchen", "P", "robocasa_h50", kitchen, KITCHEN_PROTOCOL)
    return root / "runs"


def tables_of(runs: Path, reference: Path | None = None) -> dict[str, Table]:
    dirs = sorted(p.parent for p in runs.rglob("run.json"))
    agg = aggregate(load_episodes(dirs))
    return {t.name: t for t in paper_tables(agg, load_protocols(dirs), reference)}


def measured(table: Table, label: str) -> list[float | None]:
    (row,) = [r for r in table.rows if r.label == label and not r.reported]
    return [c.value for c in row.cells]


# ----------------------------------------------------------------------------- the mapping


def test_one_mapping_knows_every_suite_and_the_layouts_test_no_names() -> None:
    assert [s.name for s in table1_suites(OFFICIAL_LIBERO)] == list(OFFICIAL)
    assert [s.name for s in table1_suites(PROCEDURAL_LIBERO)] == list(PROCEDURAL)
    for base in ("spatial", "object", "goal", "10"):
        for kind in ("lan", "object", "swap", "task"):
            info = suite_info(f"official_libero_{base}_{kind}")
            assert info is not None and (info.base, info.perturbation) == (base, kind)
            assert info.benchmark.comparable and not info.reference_key  # never a Table 1 column
    assert suite_info("official_libero_90").benchmark is OFFICIAL_LIBERO
    assert not PROCEDURAL_LIBERO.comparable and not suite_info("robocasa_h50").benchmark.comparable
    assert suite_info("metaworld_mt10") is None
    assert sorted(["zz", "libero_long", "official_libero_spatial_lan", "official_libero_10", "aa"],
                  key=suite_order) == ["official_libero_10", "libero_long", "official_libero_spatial_lan", "aa", "zz"]
    # no layout, aggregation or plot tells suites apart by their names: only benchmarks.py does
    for module in ("layouts", "aggregate", "pipeline", "plots", "render", "table"):
        source = (Path(benchmarks.__file__).parent / f"{module}.py").read_text()
        assert not re.search(r"[\"']((official_)?libero_|robocasa)", source), module


# ----------------------------------------------------------------------------- Table 1: official only


def test_the_libero_table_holds_official_numbers_only(mixed: Path) -> None:
    tables = tables_of(mixed, reference_dir())
    lib, proc = tables["libero"], tables["libero_procedural"]
    assert lib.title == "Official LIBERO benchmark: success rate (%)"
    assert lib.columns == proc.columns == ["Spatial", "Object", "Goal", "Long", "Average"]
    assert measured(lib, "P") == [0.9, 0.8, 0.7, 0.6, pytest.approx(0.75)]  # not 0.3/0.2/0.1/0.0
    assert [r.label for r in lib.rows if not r.reported] == ["P"]  # R ran only a PRO suite: no row here
    assert sum(r.reported for r in lib.rows) == 10 and PROCEDURAL_NOTE not in " ".join(lib.notes)
    assert lib.rows[1].label == "pi0 (reported)" and lib.rows[1].cells[0].value == pytest.approx(0.968)

    assert proc.title == "gdbench's procedural LIBERO-style scenes: success rate (%)"
    assert measured(proc, "P") == [0.3, 0.2, 0.1, 0.0, pytest.approx(0.15)]
    assert not any(r.reported for r in proc.rows)  # the paper's rows never beside procedural numbers
    assert any(PROCEDURAL_NOTE in n for n in proc.notes)
    rows = list(csv.DictReader(to_csv(proc).splitlines()))
    assert [(r["method"], r["kind"], r["Spatial_successes"]) for r in rows] == [("P", "measured", "3")]
    assert "LIBERO-90" not in lib.columns and "tasks_official_libero_90" in tables


def test_procedural_runs_alone_print_no_published_row_anywhere(tmp_path: Path) -> None:
    for suite, k in zip(PROCEDURAL, (3, 2, 1, 0), strict=True):
        run(tmp_path / "results", "P", suite, k)
    tables = tables_of(tmp_path / "results" / "runs", reference_dir())
    assert "libero" not in tables and "libero_pro" not in tables  # nothing official was run
    assert not any(r.reported for t in tables.values() for r in t.rows)
    assert measured(tables["libero_procedural"], "P")[:4] == [0.3, 0.2, 0.1, 0.0]
    task = tables["tasks_libero_spatial"]
    assert "procedural LIBERO-style" in task.title and any(PROCEDURAL_NOTE in n for n in task.notes)


def test_official_runs_alone_have_no_procedural_table(tmp_path: Path) -> None:
    for suite, k in zip(OFFICIAL, (9, 8, 7, 6), strict=True):
        run(tmp_path / "results", "P", suite, k)
    tables = tables_of(tmp_path / "results" / "runs", reference_dir())
    assert "libero_procedural" not in tables and "libero_pro" not in tables
    assert measured(tables["libero"], "P")[:4] == [0.9, 0.8, 0.7, 0.6]
    assert "Official LIBERO benchmark" in tables["tasks_official_libero_10"].title


# ----------------------------------------------------------------------------- LIBERO-PRO


def test_pro_table_rates_intervals_and_drops(mixed: Path) -> None:
    pro = tables_of(mixed)["libero_pro"]
    assert pro.columns == ["Method", "Clean", "Language", "Language drop", "Object", "Object drop", "Swap",
                           "Swap drop", "Task", "Task drop"]
    assert [(r.label, r.cells[0].text) for r in pro.rows] == [
        ("LIBERO-Spatial", "P"), ("LIBERO-Object", "P"), ("LIBERO-Goal", "R")]
    spatial, obj, goal = pro.rows
    text = [cell_text(c, ci=True) for c in spatial.cells]
    # Wilson 95% by hand: 9/10 -> [59.6, 98.2], 6/10 -> [31.3, 83.2], 3/10 -> [10.8, 60.3]
    assert text == ["P", "90.0 [59.6, 98.2] (10)", "60.0 [31.3, 83.2] (10)", "+30.0", "-", "-",
                    "30.0 [10.8, 60.3] (10)", "+60.0", "-", "-"]
    assert spatial.cells[3].delta == pytest.approx(0.3) and spatial.cells[7].delta == pytest.approx(0.6)
    assert [c.value for c in obj.cells[1:]] == [0.8, None, None, 0.2, None, None, None, None, None]
    assert obj.cells[5].delta == pytest.approx(0.6)
    # R has Goal task (5/10) but no clean Goal: the clean cell and the drop are absent, never zero
    assert goal.cells[1].stats is None and goal.cells[8].value == 0.5 and goal.cells[9].delta is None
    assert cell_text(goal.cells[1], ci=True) == "-" and cell_text(goal.cells[9], ci=True) == "-"
    md = to_markdown(pro)  # intervals shown even without --ci
    assert "| LIBERO-Spatial | P | 90.0 [59.6, 98.2] (10) | 60.0 [31.3, 83.2] (10) | +30.0 | - | - |" in md
    rows = list(csv.DictReader(to_csv(pro).splitlines()))
    assert rows[0]["suite"] == "LIBERO-Spatial" and rows[0]["Method"] == "P"
    assert (rows[0]["Language_successes"], rows[0]["Language_trials"]) == ("6", "10")
    assert (rows[0]["Language_ci_low"], rows[0]["Language_ci_high"], rows[0]["Language drop"]) == ("31.3", "83.2",
                                                                                                   "+30.0")
    assert rows[0]["Object_rate"] == "" and rows[0]["Object drop"] == "" and rows[2]["Clean_rate"] == ""
    assert rows[2]["Task_rate"] == "50.0" and rows[2]["Task drop"] == ""


def test_a_negative_drop_and_short_cells(tmp_path: Path) -> None:
    root = tmp_path / "results"
    run(root, "P", "official_libero_goal", 4)
    eps = [ep(pro_suite("goal", "lan"), "t0", i, True) for i in range(5)]  # 5 of the 10 trials, all succeed
    make_synthetic_run(root, "P-lan", "P", pro_suite("goal", "lan"), eps, {"trials": TRIALS, "tasks": ["t0"]})
    (row,) = tables_of(root / "runs")["libero_pro"].rows
    assert row.cells[2].short and cell_text(row.cells[2], ci=True) == "100.0 [56.6, 100.0] (5)†"
    assert row.cells[3].delta == pytest.approx(-0.6) and cell_text(row.cells[3], ci=False) == "-60.0"


# ----------------------------------------------------------------------------- kitchens


def test_kitchen_table_says_procedural_and_keeps_the_papers_rows_apart(mixed: Path) -> None:
    tables = tables_of(mixed, reference_dir())
    groups, published = tables["robocasa_h50_groups"], tables["robocasa_h50_groups_reported"]
    assert "gdbench's procedural RoboCasa-style kitchens" in groups.title
    assert any("RoboCasa's own kitchen assets are not installable here" in n for n in groups.notes)
    assert not any(r.reported for r in groups.rows) and [r.label for r in groups.rows] == ["P"]
    assert measured(groups, "P") == [1.0, 0.5, 0.5, pytest.approx(4 / 6)]
    assert published.title.startswith("Published RoboCasa results") and all(r.reported for r in published.rows)
    assert published.rows[0].label == "pi0 (reported)" and published.rows[0].cells[0].value == pytest.approx(0.14)
    assert published.notes == [("published numbers (GaussianDream paper Table 2), not measured here: printed for "
                               "reference, not comparable with robocasa_h50_groups, which is gdbench's procedural "
                               "RoboCasa-style kitchens")]
    assert "robocasa_h50_groups_reported" not in tables_of(mixed, None)  # --reference none: no published table


# ----------------------------------------------------------------------------- every format, the command


def test_report_tables_writes_every_format_and_the_latex_compiles(mixed: Path, tmp_path: Path) -> None:
    out = tmp_path / "tables"
    p = subprocess.run([sys.executable, "-m", "gdbench.cli", "report", "tables", "--runs", str(mixed), "--out",
                        str(out)], capture_output=True, text=True, cwd=REPO_DIR, timeout=120, check=False)
    assert p.returncode == 0, p.stderr
    for title in ("Official LIBERO benchmark: success rate", "gdbench's procedural LIBERO-style scenes",
                  "LIBERO-PRO (perturbed official LIBERO)", "Published RoboCasa results"):
        assert title in p.stdout, title
    for name in ("libero", "libero_procedural", "libero_pro", "robocasa_h50_groups", "robocasa_h50_groups_reported",
                 "tasks_official_libero_spatial_lan", "tasks_official_libero_90"):
        for fmt in FORMATS:
            assert (out / f"{name}.{fmt}").is_file(), f"{name}.{fmt}"
            assert f"\\input{{{name}.tex}}" in (out / "tables.tex").read_text()
    assert "+30.0" in (out / "libero_pro.html").read_text() and "+30.0" in (out / "libero_pro.tex").read_text()
    assert PROCEDURAL_NOTE in (out / "libero_procedural.md").read_text()
    assert "(reported)" not in (out / "libero_procedural.md").read_text()
    if shutil.which("pdflatex") is None:
        pytest.skip("no LaTeX engine (make setup installs one)")
    q = subprocess.run(["pdflatex", "-interaction=nonstopmode", "-halt-on-error", "tables.tex"], cwd=out,
                       capture_output=True, text=True, timeout=120, check=False)
    assert q.returncode == 0, q.stdout[-2000:]
    assert (out / "tables.pdf").stat().st_size > 1000


def test_an_earlier_libero_table_is_named_not_silently_kept(tmp_path: Path) -> None:
    from gdbench.report.pipeline import tables_report

    for suite, k in zip(PROCEDURAL, (3, 2, 1, 0), strict=True):
        run(tmp_path / "results", "P", suite, k)
    out = tmp_path / "tables"
    out.mkdir()
    (out / "libero.md").write_text("an old Table 1 with procedural numbers\n")
    (out / "libero_procedural.md").write_text("old\n")
    rep = tables_report([tmp_path / "results" / "runs"], out, ("md",), ci=False, reference_dir=reference_dir())
    assert f"note: {out / 'libero.md'} is from an earlier report" in rep.text
    assert "libero_procedural.md is from" not in rep.text  # rewritten now
    assert (out / "libero_procedural.md").read_text() != "old\n"
