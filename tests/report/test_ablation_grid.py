"""Seeded ablation grids from synthetic run folders (no simulation): the spec's train kinds and seeds,
the mean over seeds with its interval, the paired tests against the base (hand-computed p-values, Holm,
the minimum detectable effect), bold only where a variant is significantly better, provenance of
trained checkpoints (run.json, a hand-written checkpoint folder), the loss plot, and `gdbench ablate`'s
seeds, --device and provenance records with the runs and training stubbed."""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import re
from pathlib import Path
from typing import Any

import click
import pytest
from click.testing import CliRunner

from gdbench.cli import cli
from gdbench.errors import AblationSpecError, ReportError
from gdbench.paths import ablations_dir
from gdbench.protocol.results import EpisodeResult
from gdbench.report.ablation import AVERAGE, TRAIN_KINDS, grid, load_spec, trained_runs
from gdbench.report.layouts import grid_table, grid_tests_table, provenance_data_table, provenance_table
from gdbench.report.load import episodes_of, load_runs
from gdbench.report.pipeline import ablation_report
from gdbench.report.render import to_csv, to_markdown, to_text
from gdbench.report.stats import mcnemar_exact, minimum_detectable_effect, wilson_interval
from tests.synthetic_runs import make_synthetic_run

SUITE = "libero_object"
TASKS = ("t0", "t1")
TRIALS = 20
SPEC = '''[ablation]
name = "g"
suites = ["libero_object"]
switches = ["Current Reconstruction", "Future Prediction"]
{head}
[[variants]]
name = "base"
policy = "gaussiandream-native"
on = []
train = "base"

[[variants]]
name = "good"
policy = "gaussiandream-native"
on = ["Current Reconstruction"]
train = "A"

[[variants]]
name = "meh"
policy = "gaussiandream-native"
on = ["Current Reconstruction", "Future Prediction"]
train = "full"
'''


def spec_file(tmp_path: Path, head: str = "seeds = [0, 1]", body: str = SPEC) -> Path:
    tmp_path.mkdir(parents=True, exist_ok=True)
    path = tmp_path / "g.toml"
    path.write_text(body.format(head=head))
    return path


def episodes(succeeds: Any, suite: str = SUITE, init: str = "") -> list[EpisodeResult]:
    """Every (task, trial); ``succeeds(task, trial)`` decides the outcome."""
    return [EpisodeResult(suite=suite, suite_version="1", task=t, trial=i, seed=i,
                          init_state_hash=init or f"{t}-{i}", policy="p", policy_seed=0, success=succeeds(t, i),
                          steps=10) for t in TASKS for i in range(TRIALS)]


def make_runs(root: Path, spec: Any, rules: dict[tuple[str, int | None], Any], **fields: Any) -> list[Path]:
    return [make_synthetic_run(root, spec.run_id(v, SUITE, s), spec.label(v, s), SUITE, episodes(rule), **fields)
            for (v, s), rule in rules.items()]


def below(k: int) -> Any:
    return lambda task, trial: trial < k


# ----------------------------------------------------------------------------- the spec


@pytest.mark.parametrize("head, variant, message", [
    ("", 'train = "ful"', "field 'variants[0].train': unknown training variant 'ful' (did you mean 'full'?); valid: "
     + ", ".join(TRAIN_KINDS)),
    ("", "train = 3", "field 'variants[0].train': unknown training variant 3; valid: base, z"),
    ("", 'train = ""', "field 'variants[0].train': unknown training variant ''"),
    ("seeds = [0, 0, 1]", "", "field 'ablation.seeds': seeds must be distinct, got [0, 0, 1] (0 more than once)"),
    ("seeds = [-1]", "", "field 'ablation.seeds': expected a non-empty list of non-negative integers"),
    ("seeds = []", "", "field 'ablation.seeds': expected a non-empty list"),
    ("seeds = 2", "", "field 'ablation.seeds': expected a non-empty list"),
    ("seeds = [true]", "", "field 'ablation.seeds': expected a non-empty list"),
    ("seeds = [0.5]", "", "field 'ablation.seeds': expected a non-empty list"),
    ("seeds = [0, 1]", "seed = 3", "field 'variants[0].seed': the spec's ablation.seeds [0, 1] give every run its seed"),
    ("seed = [0, 1]", "", "field 'ablation.seed': unknown key (did you mean 'seeds'?)"),
])
def test_spec_mistakes_in_train_and_seeds_name_the_file_and_field(tmp_path: Path, head: str, variant: str,
                                                                   message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(f'[ablation]\nname = "x"\nsuites = ["s"]\nswitches = ["D"]\n{head}\n'
                    f'[[variants]]\nname = "a"\npolicy = "scripted"\n{variant}\n')
    with pytest.raises(AblationSpecError, match=re.escape(message)) as e:
        load_spec(path)
    assert str(path) in str(e.value)
    res = CliRunner().invoke(cli, ["ablate", "--spec", str(path), "--out", str(tmp_path)])
    assert res.exit_code == 2 and message in " ".join(res.output.split()), res.output


def test_seeds_name_runs_and_labels_apart_and_no_seeds_keeps_the_old_ones(tmp_path: Path) -> None:
    seeded = load_spec(spec_file(tmp_path))
    assert seeded.seeds == (0, 1) and seeded.run_seeds() == (0, 1)
    assert seeded.run_id("good", SUITE, 1) == "ablate-g-good-s1-libero_object"
    assert seeded.label("good", 1) == "g:good:s1"
    assert seeded.run_id("good", SUITE) == "ablate-g-good-s0-libero_object"  # the first seed's
    assert len(seeded.run_ids()) == 3 * 2
    assert [v.train for v in seeded.variants] == ["base", "A", "full"] and seeded.base is not None
    plain = load_spec(spec_file(tmp_path, head=""))
    assert plain.run_seeds() == (None,)
    assert plain.run_id("good", SUITE) == "ablate-g-good-libero_object" and plain.label("good") == "g:good"


def test_the_base_is_the_train_base_else_the_one_named_base(tmp_path: Path) -> None:
    body = SPEC.replace('train = "base"\n', "")
    assert load_spec(spec_file(tmp_path, body=body)).base.name == "base"  # type: ignore[union-attr]
    body = body.replace('name = "base"', 'name = "ref"')
    assert load_spec(spec_file(tmp_path, body=body)).base is None
    body = body.replace('train = "full"', 'train = "base"')
    assert load_spec(spec_file(tmp_path, body=body)).base.name == "meh"  # type: ignore[union-attr]


def test_the_shipped_specs() -> None:
    paper = load_spec(ablations_dir() / "gaussiandream_libero.toml")
    assert [v.name for v in paper.variants] == ["base", "A", "B", "C", "D", "full"]
    assert [v.train for v in paper.variants] == ["base", "A", "B", "C", "D", "full"]
    base = paper.variants[0]
    assert base.policy == "pi05" and base.args == {"port": 8000} and base.on == () and paper.base is base
    assert len({v.args["port"] for v in paper.variants}) == 6  # a server each
    small = load_spec(ablations_dir() / "native_small.toml")
    assert small.suites == ("libero_object",) and small.seeds == (0, 1)
    assert [(v.name, v.train, len(v.on)) for v in small.variants] == [("base", "base", 0), ("full", "full", 4)]
    assert "gdbench ablate --spec native_small --train --data" in (ablations_dir() / "native_small.toml").read_text()
    floor = load_spec(ablations_dir() / "native_floor.toml")  # the recipe's grid: base, its blind floor, full
    assert floor.seeds == (0, 1) and floor.base is floor.variants[0]
    assert [(v.name, v.train) for v in floor.variants] == [("base", "base"), ("blind", "blind"), ("full", "full")]
    assert "gdbench sidecars" in (ablations_dir() / "native_floor.toml").read_text()  # full needs them


# ----------------------------------------------------------------------------- the grid with seeds


def seeded_grid(tmp_path: Path) -> Any:
    """base 8/20 per task in both seeds; good 16/20 (8 more scenes in every seed); meh 10/20 (2 more)."""
    spec = load_spec(spec_file(tmp_path))
    rules = {(v, s): below(k) for v, k in (("base", 8), ("good", 16), ("meh", 10)) for s in (0, 1)}
    dirs = make_runs(tmp_path / "res", spec, rules)
    return spec, dirs, grid(spec, episodes_of(load_runs(dirs)), None)


def test_seeded_cells_tests_holm_and_mde_by_hand(tmp_path: Path) -> None:
    _, _, g = seeded_grid(tmp_path)
    cell = g.cells[("good", SUITE)]
    assert cell.seeds == (0, 1) and cell.trials == 2 * 40 and cell.mean == 0.8 and cell.seed_rates == (0.8, 0.8)
    lo, hi = cell.interval  # seeds that agree: about the interval of 64 of 80 trials
    wlo, whi = wilson_interval(64, 80)
    assert lo == pytest.approx(wlo, abs=0.04) and hi == pytest.approx(whi, abs=0.04) and lo < 0.8 < hi
    good, meh = g.tests[("good", SUITE)], g.tests[("meh", SUITE)]
    # good: 16 scenes (trials 8-15 of both tasks) where the variant succeeds in both seeds and the base in
    # neither, the rest concordant: p = 2 / 2^16; meh: 4 such scenes, p = 2 / 2^4
    assert (good.pairs, good.seeds_variant, good.seeds_base, good.unpaired) == (40, 2, 2, 0)
    assert good.p_value == pytest.approx(2 / 2**16) and meh.p_value == pytest.approx(2 / 2**4)
    assert good.p_holm == pytest.approx(2 * 2 / 2**16) and meh.p_holm == pytest.approx(0.125)  # Holm: x2, then x1
    assert good.base_rate == 0.4 and good.variant_rate == 0.8 and meh.difference == pytest.approx(0.1)
    assert good.mde == pytest.approx(minimum_detectable_effect(80, 80, 0.4))
    assert 0.2 < good.mde < 0.25  # type: ignore[operator]
    assert good.better and not meh.significant and not meh.better
    assert ("base", SUITE) not in g.tests and AVERAGE not in {scope for _, scope in g.tests}  # one suite


def test_bold_only_where_significantly_better_never_the_best_mean(tmp_path: Path) -> None:
    _, _, g = seeded_grid(tmp_path)
    table = grid_table(g)
    row = next(r for r in table.rows if r.label.startswith("libero_object"))
    assert [c.best for c in row.cells] == [False, True, False]  # good bold; meh higher than base, not significant
    assert row.cells[1].text.startswith("80.0 [") and row.cells[1].text.endswith("(2x40)")
    # good is the best mean (45% against 40%) but not significant, meh significantly worse: nothing bold
    # (the old grid bolded the best average)
    worse = load_spec(spec_file(tmp_path / "w"))
    rules = {(v, s): below(k) for v, k in (("base", 8), ("good", 9), ("meh", 3)) for s in (0, 1)}
    w = grid(worse, episodes_of(load_runs(make_runs(tmp_path / "w" / "res", worse, rules))), None)
    assert w.tests[("meh", SUITE)].significant and w.tests[("meh", SUITE)].difference < 0  # significantly worse
    cells = next(r for r in grid_table(w).rows if r.label.startswith("libero_object")).cells
    assert not any(c.best for c in cells)
    md = to_markdown(grid_table(w))
    assert "**" not in md.split("\n- ")[0].split("\n", 2)[2]  # no bold cell in the table body


def test_the_printed_grid_and_its_tests_table(tmp_path: Path) -> None:
    _, _, g = seeded_grid(tmp_path)
    text = to_text(grid_table(g))
    assert "Trained as" in text and "vs base: libero_object (procedural)" in text
    assert "+40.0 (p=6.1e-05)" in text and "+10.0 (p=0.12)" in text
    assert "hierarchical bootstrap" in text and "never the best mean alone" in text
    tests = grid_tests_table(g)
    assert tests is not None
    rows = list(csv.DictReader(to_csv(tests).splitlines()))
    assert [(r["scope"], r["variant"], r["result"]) for r in rows] == [
        (SUITE, "good", "better"), (SUITE, "meh", "not significant")]
    assert rows[0]["pairs"] == "40" and rows[0]["difference"] == "+40.0" and rows[1]["p"] == "0.125"


def test_seeds_that_disagree_widen_the_cell_and_a_missing_seed_is_said(tmp_path: Path) -> None:
    spec = load_spec(spec_file(tmp_path))
    rules = {("base", 0): below(2), ("base", 1): below(18), ("good", 0): below(10), ("good", 1): below(10),
             ("meh", 0): below(10)}  # meh's seed 1 did not run
    g = grid(spec, episodes_of(load_runs(make_runs(tmp_path / "res", spec, rules))), None)
    base, good = g.cells[("base", SUITE)], g.cells[("good", SUITE)]
    assert base.mean == good.mean == 0.5 and base.seed_rates == (0.1, 0.9)
    assert base.interval[1] - base.interval[0] > 3 * (good.interval[1] - good.interval[0])
    meh = g.cells[("meh", SUITE)]
    assert meh.seeds == (0,) and meh.trials == 40
    assert g.tests[("meh", SUITE)].seeds_variant == 1 and g.tests[("meh", SUITE)].seeds_base == 2
    assert "(1x40)" in to_text(grid_table(g))


def test_zero_width_intervals_are_said_with_the_wilson_interval(tmp_path: Path) -> None:
    spec = load_spec(spec_file(tmp_path))
    rules = {(v, s): below(k) for v, k in (("base", 0), ("good", 20), ("meh", 10)) for s in (0, 1)}
    g = grid(spec, episodes_of(load_runs(make_runs(tmp_path / "res", spec, rules))), None)
    assert g.cells[("base", SUITE)].interval == (0.0, 0.0) and g.cells[("good", SUITE)].interval == (1.0, 1.0)
    note = next(n for n in grid_table(g).notes if n.startswith("zero-width intervals"))
    hi = wilson_interval(0, 80)[1]
    assert f"base on {SUITE}: [0.0, {100 * hi:.1f}] of 80 trials pooled" in note and "meh" not in note


def test_unequal_seed_counts_pair_by_scene_over_seed_means(tmp_path: Path) -> None:
    # base: one seed; good: two seeds, one like the base, one succeeding on 4 more scenes: each of those
    # scenes differs by +1/2 (held as +1 = 1/2 x 1 x 2), the rest by 0: p = 2 / 2^4
    spec = load_spec(spec_file(tmp_path))
    rules = {("base", 0): below(5), ("good", 0): below(5), ("good", 1): below(7)}
    g = grid(spec, episodes_of(load_runs(make_runs(tmp_path / "res", spec, rules))), None)
    t = g.tests[("good", SUITE)]
    assert (t.pairs, t.seeds_variant, t.seeds_base) == (40, 2, 1)
    assert t.p_value == pytest.approx(2 / 2**4) and t.difference == pytest.approx(0.05)
    assert ("meh", SUITE) not in g.tests  # no runs


def test_partial_seeds_pair_only_common_scenes(tmp_path: Path) -> None:
    spec = load_spec(spec_file(tmp_path))
    dirs = make_runs(tmp_path / "res", spec, {("base", 0): below(5), ("base", 1): below(5), ("good", 0): below(9)})
    short = [e for e in episodes(below(9)) if e.trial < 10]  # seed 1 half done
    dirs.append(make_synthetic_run(tmp_path / "res", spec.run_id("good", SUITE, 1), spec.label("good", 1), SUITE,
                                   short))
    t = grid(spec, episodes_of(load_runs(dirs)), None).tests[("good", SUITE)]
    assert (t.pairs, t.unpaired) == (20, 20)


def test_different_init_states_are_not_paired(tmp_path: Path) -> None:
    spec = load_spec(spec_file(tmp_path))
    dirs = make_runs(tmp_path / "res", spec, {("base", 0): below(5)})
    dirs.append(make_synthetic_run(tmp_path / "res", spec.run_id("good", SUITE, 0), spec.label("good", 0), SUITE,
                                   episodes(below(9), init="other")))
    with pytest.raises(ReportError, match="different init states"):
        grid(spec, episodes_of(load_runs(dirs)), None)


def test_without_seeds_one_run_per_variant_and_exact_mcnemar(tmp_path: Path) -> None:
    spec = load_spec(spec_file(tmp_path, head=""))
    rules = {("base", None): below(8), ("good", None): lambda t, i: i < 14 and i != 3, ("meh", None): below(9)}
    g = grid(spec, episodes_of(load_runs(make_runs(tmp_path / "res", spec, rules))), None)
    t = g.tests[("good", SUITE)]
    assert t.p_value == pytest.approx(mcnemar_exact(2, 12))  # b: trial 3 of each task; c: trials 8-13
    table = grid_table(g)
    row = next(r for r in table.rows if r.label.startswith("libero_object"))
    lo, hi = wilson_interval(16, 40)
    assert row.cells[0].text == f"40.0 [{100 * lo:.1f}, {100 * hi:.1f}] (40)"  # one run: the Wilson interval
    assert [c.best for c in row.cells] == [False, True, False]


def test_no_base_no_tests_and_nothing_bold(tmp_path: Path) -> None:
    body = SPEC.replace('name = "base"', 'name = "ref"').replace('train = "base"\n', "")
    spec = load_spec(spec_file(tmp_path, body=body))
    rules = {(v, s): below(k) for v, k in (("ref", 2), ("good", 18), ("meh", 10)) for s in (0, 1)}
    g = grid(spec, episodes_of(load_runs(make_runs(tmp_path / "res", spec, rules))), None)
    assert g.base is None and not g.tests
    table = grid_table(g)
    assert not any(c.best for r in table.rows for c in r.cells)
    assert any("no base variant" in n for n in table.notes) and grid_tests_table(g) is None


def test_average_over_suites_tests_every_scene(tmp_path: Path) -> None:
    spec = dataclasses.replace(load_spec(spec_file(tmp_path)), suites=(SUITE, "libero_spatial"))
    dirs = []
    for (v, k) in (("base", 8), ("good", 16), ("meh", 8)):
        for s in (0, 1):
            for suite in spec.suites:
                dirs.append(make_synthetic_run(tmp_path / "res", spec.run_id(v, suite, s), spec.label(v, s), suite,
                                               episodes(below(k if suite == SUITE else 8), suite)))
    g = grid(spec, episodes_of(load_runs(dirs)), None)
    avg = g.cells[("good", AVERAGE)]
    assert avg.mean == pytest.approx((0.8 + 0.4) / 2) and avg.trials == 2 * 80
    t = g.tests[("good", AVERAGE)]
    assert t.pairs == 80 and t.p_value == pytest.approx(2 / 2**16)
    assert g.tests[("meh", AVERAGE)].p_value == 1.0 and g.average("good") == avg.mean


# ----------------------------------------------------------------------------- provenance


def prov(variant: str, seed: int, steps: int = 100, sha: str = "cd" * 32) -> dict[str, Any]:
    history = [{"step": k + 1, "loss": 1.0 / (k + 1), "lr": 3e-4, **({"action": 0.9 / (k + 1)} if k >= 10 else {}),
                **({} if variant == "base" else {"gd": 0.5 / (k + 1)})} for k in range(steps)]
    return {"checkpoint": f"/ck/{variant}/seed-{seed}", "checkpoint_sha256": "ab" * 32, "variant": variant,
            "seed": seed, "code_commit": "3d170b9" + "0" * 33, "model_config": {"grid": 6}, "train_config": {},
            "action_steps": steps, "stage1_steps": 0 if variant == "base" else 10, "wall_time_s": 61.2,
            "device": "cpu", "eval_weights": "ema",
            "data": [{"file": "data/demos/libero_object/t0.hdf5", "sha256": sha, "demos": 50,
                      "sidecars_sha256": None if variant == "base" else "ef" * 32, "recorded_by": "gdbench 3d170b9",
                      "action_noise": 0.1}],
            "final_losses": {"action": 0.23, **({} if variant == "base" else {"gd": 0.41})}, "history": history}


def native_runs(tmp_path: Path, provs: dict[tuple[str, int], dict[str, Any]]) -> tuple[Any, list[Path]]:
    spec = load_spec(spec_file(tmp_path))
    dirs = []
    for (v, s), p in provs.items():
        d = make_synthetic_run(tmp_path / "res", spec.run_id(v, SUITE, s), spec.label(v, s), SUITE, episodes(below(8)),
                               policy_card="gaussiandream-native",
                               policy_params={"checkpoint": f"/ck/{v}/seed-{s}"})
        if p:
            meta = json.loads((d / "run.json").read_text())
            meta["provenance"] = p
            (d / "run.json").write_text(json.dumps(meta))
        dirs.append(d)
    return spec, dirs


def test_provenance_table_from_run_json(tmp_path: Path) -> None:
    from gdbench.report.ablation import run_metas

    spec, dirs = native_runs(tmp_path, {("base", 0): prov("base", 0), ("good", 1): prov("good", 1, steps=80),
                                        ("good", 0): {}})
    trained = trained_runs(spec, run_metas(dirs))
    assert [(t.variant, t.seed) for t in trained] == [("base", 0), ("good", 0), ("good", 1)]  # the spec's order
    table = provenance_table(trained)
    assert table is not None
    rows = {(r["variant"], r["seed"]): r for r in csv.DictReader(to_csv(table).splitlines())}
    base = rows[("base", "0")]
    assert base["checkpoint_sha256"] == "ab" * 6 and base["code_commit"] == "3d170b900000"
    assert base["recorded_by"] == "gdbench 3d170b9" and base["action_steps"] == "100" and base["stage1_steps"] == "0"
    assert base["final_losses"] == "action 0.23" and base["wall_time_s"] == "61.2" and base["device"] == "cpu"
    assert base["data"].endswith("(1 files)") and base["demos"] == "50"
    assert rows[("good", "0")]["code_commit"] == "unknown"  # a run without a record
    notes = " ".join(table.notes)
    assert "no provenance recorded for good s0" in notes and "unequal budgets" in notes
    assert "training demos" not in notes  # the same demos; the base reads no sidecars, the others do
    data = provenance_data_table(trained)
    assert data is not None and len(data.rows) == 2


def test_given_provenance_fills_runs_without_a_record_and_other_data_are_flagged(tmp_path: Path) -> None:
    from gdbench.report.ablation import run_metas

    spec, dirs = native_runs(tmp_path, {("base", 0): prov("base", 0), ("good", 0): {}})
    trained = trained_runs(spec, run_metas(dirs), {"/ck/good/seed-0": prov("good", 0, sha="99" * 32)})
    assert trained[1].provenance["checkpoint_sha256"] == "ab" * 32
    notes = " ".join(provenance_table(trained).notes)  # type: ignore[union-attr]
    assert "differ in training demos" in notes and "unequal budgets" not in notes


def test_the_report_writes_grid_tests_provenance_and_loss_plots(tmp_path: Path) -> None:
    spec, dirs = native_runs(tmp_path, {(v, s): prov(v, s) for v in ("base", "good") for s in (0, 1)})
    out = tmp_path / "out"
    rep = ablation_report(spec, dirs, out, None)
    names = {p.name for p in rep.written}
    assert names == {"grid.csv", "grid.md", "grid.tex", "grid_data.csv", "grid_tests.csv", "grid_tests.md",
                     "grid_tests.tex", "provenance.csv", "provenance.md", "provenance.json", "losses.csv",
                     "provenance_data.csv", "provenance_data.md", "losses.png", "losses.pdf"}
    assert "Provenance of the trained checkpoints" in rep.text and "paired tests against base" in rep.text
    saved = json.loads((out / "provenance.json").read_text())
    assert [(p["variant"], p["seed"]) for p in saved] == [("base", 0), ("base", 1), ("good", 0), ("good", 1)]
    assert "history" not in saved[0] and saved[0]["checkpoint_sha256"] == "ab" * 32
    losses = list(csv.DictReader((out / "losses.csv").read_text().splitlines()))
    assert len(losses) == 4 * 100 and losses[0]["action"] == "" and losses[10]["action"] != ""
    assert (out / "losses.png").stat().st_size > 10_000 and (out / "losses.pdf").read_bytes()[:4] == b"%PDF"


def test_the_loss_figure_has_a_line_per_variant_and_seed(tmp_path: Path) -> None:
    from gdbench.report.ablation import run_metas
    from gdbench.report.ablation_plot import losses_figure, moving_average

    assert moving_average([1.0, 3.0, 5.0, 7.0], 2) == [1.0, 2.0, 4.0, 6.0]
    spec, dirs = native_runs(tmp_path, {(v, s): prov(v, s) for v in ("base", "good") for s in (0, 1)})
    fig = losses_figure(trained_runs(spec, run_metas(dirs)))
    action, gd = fig.axes
    assert [line.get_label() for line in action.get_lines()] == ["base s0", "base s1", "good s0", "good s1"]
    assert [line.get_label() for line in gd.get_lines()] == ["good s0", "good s1"]  # the base has no Gaussian loss
    assert action.get_lines()[0].get_xdata()[0] == 11  # the action loss starts after Stage I


# ----------------------------------------------------------------------------- gdbench ablate


def checkpoint(folder: Path, seed: int) -> Path:
    """A checkpoint folder written by hand: weight files (any bytes) and a checkpoint.json."""
    folder.mkdir(parents=True)
    for i, name in enumerate(("model.safetensors", "ema.safetensors", "optimizer.safetensors")):
        (folder / name).write_bytes(bytes([i]) * 64)
    history = [{"step": k, "loss": 1.0, "action": 0.5 + k, "lr": 1e-4} for k in range(1, 61)]
    (folder / "checkpoint.json").write_text(json.dumps({
        "format": "gdbench-gaussiandream/1", "model": {"grid": 6}, "train": {"variant": "base", "seed": seed},
        "step": 60, "code_commit": "c0ffee" * 6, "action_steps": 60, "stage1_steps": 0, "wall_time_s": 3.5,
        "device": "cpu", "eval_weights": "ema", "history": history,
        "data": [{"file": "d.hdf5", "sha256": "12" * 32, "demos": 5, "sidecars_sha256": None,
                  "recorded_by": "gdbench abc", "action_noise": 0.1}]}))
    return folder


def stub_ablate(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> dict[str, list[Any]]:
    """gdbench ablate with training and runs replaced by stubs that record their calls (the run stub
    writes a synthetic run folder as `gdbench run` would name and label it)."""
    from gdbench.cli import evaluation, training

    calls: dict[str, list[Any]] = {"train": [], "run": [], "device": []}

    def check_device(device: str) -> str:
        calls["device"].append(device)
        if device == "cuda:7":
            raise click.BadParameter("'cuda:7' is not available here", param_hint="--device")
        return device

    def train(spec: str, v: Any, data_dir: Path, root: Path, steps: int, threads: int, model_cfg: Any,
              device: str = "cpu", seed: int | None = None, train_overrides: dict[str, Any] | None = None) -> Any:
        calls["train"].append((v.name, seed, device, steps))
        assert train_overrides == {"batch": 32}  # --batch's default: every variant alike
        ckpt = root / "checkpoints" / spec / v.name / f"seed-{seed}"
        if not ckpt.exists():
            checkpoint(ckpt, seed or 0)
        return dataclasses.replace(v, policy="gaussiandream-native", args={"checkpoint": str(ckpt)})

    def run(**kw: Any) -> None:
        calls["run"].append(kw)
        if kw.get("resume"):
            return
        ckpt = json.loads(kw["policy_args"][0].partition("=")[2])
        rdir = make_synthetic_run(Path(kw["out"]), kw["run_id"], kw["label"], kw["suite"],
                                  episodes(below(8 + 4 * ("full" in kw["run_id"])), kw["suite"]),
                                  policy_card=kw["policy"], policy_params={"checkpoint": ckpt},
                                  policy_seed=kw["policy_seed"])
        evaluation.record_provenance(rdir)  # as gdbench run does once its episodes are stored

    monkeypatch.setattr(training, "check_device", check_device, raising=False)
    monkeypatch.setattr(evaluation, "train_ablation_variant", train)
    monkeypatch.setattr(evaluation, "run", run)
    monkeypatch.setattr(training, "model_config", lambda scale, sets: None)
    monkeypatch.setattr(evaluation, "model_config", lambda scale, sets: None)
    return calls


def test_ablate_trains_and_evaluates_every_variant_x_seed_and_records_provenance(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("gdbench.models.gaussiandream.provenance")
    calls = stub_ablate(monkeypatch, tmp_path)
    out = tmp_path / "res"
    args = ["ablate", "--spec", "native_small", "--train", "--data", str(tmp_path), "--steps", "60", "--device", "cpu",
            "--out", str(out)]
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 0, res.output
    assert calls["device"] == ["cpu"]
    assert calls["train"] == [("base", 0, "cpu", 60), ("base", 1, "cpu", 60), ("full", 0, "cpu", 60),
                              ("full", 1, "cpu", 60)]
    assert [(c["run_id"], c["label"], c["policy_seed"]) for c in calls["run"]] == [
        (f"ablate-native_small-{v}-s{s}-libero_object", f"native_small:{v}:s{s}", s)
        for v in ("base", "full") for s in (0, 1)]
    meta = json.loads((out / "runs" / "ablate-native_small-full-s1-libero_object" / "run.json").read_text())
    ckpt = out / "checkpoints" / "native_small" / "full" / "seed-1"
    weights = b"".join((ckpt / n).read_bytes() for n in ("model.safetensors", "ema.safetensors",
                                                         "optimizer.safetensors"))
    assert meta["provenance"]["checkpoint_sha256"] == hashlib.sha256(weights).hexdigest()
    assert meta["provenance"]["code_commit"] == "c0ffee" * 6 and "history" not in meta["provenance"]  # in the checkpoint
    assert "native_small:full:s1" not in res.output  # the grid names variants, not labels
    assert "Provenance of the trained checkpoints" in res.output and "c0ffeec0ffee" in res.output
    assert "vs base: libero_object" in res.output
    grid_dir = out / "ablations" / "native_small"
    assert (grid_dir / "losses.png").is_file() and (grid_dir / "provenance.csv").is_file()
    # a second call resumes every run (and trains nothing new: the stub reuses its checkpoints)
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 0, res.output
    assert sum(1 for c in calls["run"] if c.get("resume")) == 4
    # --report-only: the grid and provenance from the runs' records
    res = CliRunner().invoke(cli, ["ablate", "--spec", "native_small", "--report-only", "--out", str(out)])
    assert res.exit_code == 0 and "c0ffeec0ffee" in res.output, res.output
    assert "has changed since it was evaluated" not in res.output
    # a checkpoint retrained after its run: the table keeps what was evaluated and says so
    (ckpt / "ema.safetensors").write_bytes(b"other weights")
    res = CliRunner().invoke(cli, ["ablate", "--spec", "native_small", "--report-only", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "the checkpoint of full s1 has changed since it was evaluated" in " ".join(res.output.split())
    assert hashlib.sha256(weights).hexdigest()[:12] in res.output


def test_device_is_checked_before_anything_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls = stub_ablate(monkeypatch, tmp_path)
    res = CliRunner().invoke(cli, ["ablate", "--spec", "native_small", "--train", "--data", str(tmp_path),
                                   "--device", "cuda:7", "--out", str(tmp_path / "res")])
    assert res.exit_code == 2 and "'cuda:7' is not available here" in res.output, res.output
    assert calls["train"] == [] and calls["run"] == [] and not (tmp_path / "res").exists()
    res = CliRunner().invoke(cli, ["ablate", "--spec", "native_small", "--device", "cpu", "--out", str(tmp_path)])
    assert res.exit_code == 2 and "--device chooses where --train trains" in res.output


def test_baselines_test_every_other_variant_against_the_best_of_them(tmp_path: Path) -> None:
    # good and meh are the baselines: good (16/20) is the better, so base and meh are tested against it
    spec = load_spec(spec_file(tmp_path, head='seeds = [0, 1]\nbaselines = ["meh", "good"]'))
    assert spec.baselines == ("meh", "good")
    rules = {(v, s): below(k) for v, k in (("base", 8), ("good", 16), ("meh", 10)) for s in (0, 1)}
    g = grid(spec, episodes_of(load_runs(make_runs(tmp_path / "res", spec, rules))), None)
    assert g.base == "good" and set(g.tests) == {("base", SUITE), ("meh", SUITE)}
    assert g.tests[("base", SUITE)].difference == pytest.approx(-0.4) and g.tests[("base", SUITE)].significant
    assert any(n.startswith("tested against the best baseline: good (highest mean on libero_object of meh 50.0%, "
                            "good 80.0%)") for n in g.notes), g.notes
    assert "vs good" in to_text(grid_table(g))


@pytest.mark.parametrize("head, message", [
    ('baselines = ["gud"]', ("field 'ablation.baselines': unknown variant 'gud' (did you mean 'good'?); "
                             "variants: base, good, meh")),
    ("baselines = []", "field 'ablation.baselines': expected a non-empty list of variant names"),
    ('baselines = "good"', "field 'ablation.baselines': expected a non-empty list of variant names"),
])
def test_baselines_must_name_variants(tmp_path: Path, head: str, message: str) -> None:
    with pytest.raises(AblationSpecError, match=re.escape(message)):
        load_spec(spec_file(tmp_path, head=head))
