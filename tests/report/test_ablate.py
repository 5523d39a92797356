"""`gdbench ablate`: the shipped example spec run for real (a slice), resumed, and its grid;
the paper's spec validated; mistakes in a spec reported with file and field."""

from __future__ import annotations

import csv
import dataclasses
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from gdbench.paths import REPO_DIR, ablations_dir, reference_dir
from gdbench.report.ablation import AblationSpecError, grid, load_spec
from gdbench.report.layouts import grid_table
from gdbench.report.render import latex_document, to_csv, to_latex

CLI = [sys.executable, "-m", "gdbench.cli"]
SLICE = ["--suite", "libero_spatial", "--task", "on_stove", "--trials", "2", "--workers", "2"]


def gdbench(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=600, cwd=REPO_DIR, check=False)


def test_example_ablation_runs_resumes_and_prints_the_grid(tmp_path: Path) -> None:
    p = gdbench("ablate", "--spec", "example_noise", *SLICE, "--out", str(tmp_path))
    assert p.returncode == 0, p.stderr
    runs = sorted(d.name for d in (tmp_path / "runs").iterdir())
    assert runs == [f"ablate-example_noise-{v}-libero_spatial" for v in ("clean", "noisy", "very_noisy")]
    out = tmp_path / "ablations" / "example_noise"
    rows = {r["row"]: r for r in csv.DictReader((out / "grid.csv").read_text().splitlines())}
    assert list(rows["Action noise"].values()) == ["Action noise", "0", "1", "1"]
    assert list(rows["Large noise"].values()) == ["Large noise", "0", "0", "1"]
    assert "LIBERO-Spatial" not in rows  # gdbench's procedural scenes are not named as LIBERO's suite
    clean = rows["libero_spatial (procedural)"]["clean"]
    assert clean == "100.0 [34.2, 100.0] (2)"  # the expert without noise solves the slice (Wilson interval)
    assert rows["libero_spatial (procedural)"]["very_noisy"] == "0.0 [0.0, 65.8] (2)"  # std 1.5 on every arm action
    assert "no base variant" in (out / "grid.md").read_text()  # no variant is the base: no tests, nothing bold
    md = (out / "grid.md").read_text()
    assert "| Action noise | ✗ | ✓ | ✓ |" in md
    assert "not comparable with published LIBERO numbers" in md
    # a second call resumes: every episode is already there, the grid is the same
    before = (out / "grid.csv").read_text()
    q = gdbench("ablate", "--spec", "example_noise", *SLICE, "--out", str(tmp_path))
    assert q.returncode == 0, q.stderr
    assert q.stdout.count("resuming") == 3 and "(2 episodes already done)" in q.stdout
    assert (out / "grid.csv").read_text() == before
    r = gdbench("ablate", "--spec", "example_noise", "--suite", "libero_spatial", "--report-only", "--out",
                str(tmp_path))
    assert r.returncode == 0 and "100.0 [34.2, 100.0] (2)" in r.stdout
    s = gdbench("ablate", "--spec", "example_noise", "--suite", "libero_spatial", "--task", "on_stove",
                "--trials", "3", "--out", str(tmp_path))
    assert s.returncode == 2 and "exists with trials=2" in s.stderr


def test_the_papers_spec_and_its_reported_averages() -> None:
    spec = load_spec(ablations_dir() / "gaussiandream_libero.toml")
    assert [v.name for v in spec.variants] == ["base", "A", "B", "C", "D", "full"]
    assert spec.switches == ("Current Reconstruction", "Future Prediction", "Rendering Branch", "Depth Branch")
    assert [v.policy for v in spec.variants] == ["pi05"] + ["gaussiandream"] * 5
    assert spec.variants[0].on == () and spec.variants[1].on == ("Current Reconstruction",)
    assert len(spec.variants[5].on) == 4 and spec.base is spec.variants[0]
    g = grid(spec, [], reference_dir())
    assert g.reported == pytest.approx({"base": 0.967, "A": 0.970, "B": 0.973, "C": 0.975, "D": 0.972, "full": 0.984})
    header, *rows = csv.reader(to_csv(grid_table(g)).splitlines())
    assert header == ["row", "base", "A", "B", "C", "D", "full"]
    by_label = {r[0]: r[1:] for r in rows}
    assert rows[0] == ["Current Reconstruction", "0", "1", "1", "1", "1", "1"]
    assert rows[1] == ["Future Prediction", "0", "0", "0", "1", "1", "1"]
    assert by_label["Trained as"] == ["base", "A", "B", "C", "D", "full"]
    assert rows[-1] == ["Reported average", "96.7", "97.0", "97.3", "97.5", "97.2", "98.4"]
    assert set(by_label["Average"]) == {"-"}  # nothing measured yet
    assert by_label["vs base: Average"] == ["base", "-", "-", "-", "-", "-"]  # no tests without runs


def test_reported_averages_never_sit_beside_procedural_suites() -> None:
    spec = dataclasses.replace(load_spec(ablations_dir() / "gaussiandream_libero.toml"),
                               suites=("libero_spatial", "libero_object"))
    table = grid_table(grid(spec, [], reference_dir()))
    assert "Reported average" not in [r.label for r in table.rows]
    assert any("reported averages are not shown" in n for n in table.notes)


@pytest.mark.skipif(shutil.which("pdflatex") is None, reason="no LaTeX engine (make setup installs one)")
def test_grid_latex_compiles(tmp_path: Path) -> None:
    spec = load_spec(ablations_dir() / "gaussiandream_libero.toml")
    (tmp_path / "grid.tex").write_text(latex_document([to_latex(grid_table(grid(spec, [], reference_dir())))]))
    p = subprocess.run(["pdflatex", "-interaction=nonstopmode", "-halt-on-error", "grid.tex"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120, check=False)
    assert p.returncode == 0, p.stdout[-2000:]


@pytest.mark.parametrize("body, message", [
    (('[ablation]\nname = "x"\nsuites = ["libero_spatial"]\nswitches = ["Depth"]\n'
     '[[variants]]\nname = "a"\npolicy = "scripted"\non = ["Dept"]\n'), "unknown switch 'Dept' (did you mean 'Depth'?)"),
    ('[ablation]\nname = "x"\nsuites = ["libero_spatial"]\nswitches = ["Depth"]\n',
     "needs at least one [[variants]]"),
    ('[ablation]\nname = "x"\nsuite = ["libero_spatial"]\n', "field 'ablation.suite': unknown key (did you mean"),
    (('[ablation]\nname = "x"\nsuites = ["libero_spatial"]\nswitches = ["D"]\n[[variants]]\nname = "a"\n'
     'policy = "scripted"\n[[variants]]\nname = "a"\npolicy = "random"\n'), "duplicate variant name 'a'"),
])
def test_spec_mistakes_name_the_field(body: str, message: str, tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(body)
    with pytest.raises(AblationSpecError, match=re.escape(message)):
        load_spec(path)
    p = gdbench("ablate", "--spec", str(path), "--out", str(tmp_path))
    assert p.returncode == 2 and "Traceback" not in p.stderr and str(path) in p.stderr


def test_unknown_spec_name() -> None:
    p = gdbench("ablate", "--spec", "example_nois")
    assert p.returncode == 2 and "did you mean 'example_noise'" in p.stderr


def test_a_variant_sets_run_settings_by_the_requests_names(tmp_path: Path) -> None:
    """A variant's run settings are EvalRequest's: a typo is named with the valid keys, a bad value with the
    variant, and a good one reaches the run (run.json records it)."""
    head = '[ablation]\nname = "x"\nsuites = ["libero_spatial"]\nswitches = ["D"]\n[[variants]]\nname = "a"\n' \
           'policy = "scripted"\n'
    for extra, message in (('latency_mss = 50\n', "unknown key (did you mean 'latency_ms'?)"),
                           ('execution = "later"\n', "variant 'a'"), ('batch = 0\n', "batch must be a positive")):
        path = tmp_path / "bad.toml"
        path.write_text(head + extra)
        p = gdbench("ablate", "--spec", str(path), "--out", str(tmp_path))
        assert p.returncode == 2 and message in " ".join(p.stderr.split()) and "Traceback" not in p.stderr, p.stderr
        assert not (tmp_path / "runs").exists()
    path = tmp_path / "good.toml"
    path.write_text(head + 'latency_ms = 60\nexecution = "hold"\nsave_actions = false\nperturb = ["camera=small"]\n')
    p = gdbench("ablate", "--spec", str(path), "--suite", "libero_spatial", "--task", "on_stove", "--trials", "1",
                "--workers", "1", "--out", str(tmp_path))
    assert p.returncode == 0, p.stderr
    import json

    cfg = json.loads((tmp_path / "runs" / "ablate-x-a-libero_spatial" / "run.json").read_text())["config"]
    assert cfg["save_actions"] is False and cfg["perturbations"] == ["camera=small"], cfg
    assert cfg["latency"]["execution"] == "hold" and "60" in json.dumps(cfg["latency"]), cfg["latency"]
