"""Runs told apart in tables: the default row label says the checkpoint or the server, two runs of one
label that evaluated different policies never become one row, a resumed run keeps its label, and a
run.json written before labels said more still reports."""

from __future__ import annotations

import json
import signal
from pathlib import Path
from types import SimpleNamespace

import pytest
from servers import start_server
from synthetic_runs import make_synthetic_run

from gdbench.api import prepare_run
from gdbench.errors import GdbenchError
from gdbench.protocol.labels import default_label, server_record
from gdbench.protocol.results import EpisodeResult
from gdbench.report.aggregate import aggregate
from gdbench.report.layouts import paper_tables, suite_table
from gdbench.report.load import episodes_of, find_runs, load_runs, protocols_of
from gdbench.report.render import to_text

SUITE, TASKS = "libero_spatial", ("on_stove", "table_center")
CARD = "gaussiandream-native"


def ep(task: str, trial: int, success: bool, suite: str = SUITE) -> EpisodeResult:
    return EpisodeResult(suite=suite, suite_version="1", task=task, trial=trial, seed=trial, init_state_hash="h",
                         policy=CARD, policy_seed=0, success=success, steps=10)


def native_run(root: Path, run_id: str, checkpoint: str, successes: int, label: str = CARD, suite: str = SUITE,
               **fields: object) -> Path:
    """A run of the native card on ``checkpoint``: ``successes`` of each task's 4 trials succeed."""
    eps = [ep(t, i, i < successes, suite) for t in TASKS for i in range(4)]
    params = {"checkpoint": checkpoint, "weights": "ema", "threads": 1} | dict(fields.pop("params", {}))
    fields.setdefault("policy_adapter", "gaussiandream_native")
    return make_synthetic_run(root, run_id, label, suite, eps, {"trials": 4, "tasks": list(TASKS)},
                              policy_params=params, **fields)


def report(root: Path) -> tuple[object, str, str]:
    """The aggregate, the per-suite table and the procedural LIBERO table of every run under ``root``."""
    runs = load_runs(find_runs([root]))
    agg = aggregate(episodes_of(runs))
    (libero,) = [t for t in paper_tables(agg, protocols_of(runs), None) if t.name == "libero_procedural"]
    return agg, to_text(suite_table(agg)), to_text(libero)


# ----------------------------------------------------------------------------- the default label


def test_the_default_label_says_the_checkpoint_or_the_server() -> None:
    assert default_label("scripted", {"noise": 0.0}) == "scripted"
    assert default_label(CARD, {"checkpoint": "checkpoints/gd-full"}, "full-2500") == f"{CARD}@full-2500"
    assert default_label(CARD, {"checkpoint": "checkpoints/gd-full/"}) == f"{CARD}@gd-full"
    plain = {"url": "ws://gpu-box:8000", "metadata": {}}
    assert default_label("remote", {"host": "gpu-box"}, "", plain) == "remote@gpu-box:8000"
    served = {"url": "ws://127.0.0.1:8001", "metadata": {"gdbench": {"policy": CARD}}}
    assert default_label("remote", {}, "", served) == f"{CARD}@127.0.0.1:8001"
    checkpoint = {"url": "ws://127.0.0.1:8001", "metadata": {"gdbench": {"policy": CARD, "identity": "full-2500"}}}
    assert default_label("remote", {}, "", checkpoint) == f"{CARD}@full-2500@127.0.0.1:8001"


def test_the_server_record_is_json_safe() -> None:
    probe = SimpleNamespace(url="ws://h:1", metadata={"gdbench": {"policy": "p", "history": (0, 5)},
                                                      "norm": float("nan"), "blob": b"\0" * 9, "big": list(range(1000))})
    rec = server_record(probe)
    assert json.loads(json.dumps(rec, allow_nan=False)) == {
        "url": "ws://h:1", "metadata": {"gdbench": {"policy": "p", "history": [0, 5]}, "norm": "nan",
                                        "blob": "<bytes>", "big": "<list>"}, "verifiable": True}
    assert server_record(object()) == {}


# ----------------------------------------------------------------------------- two runs, two rows


def test_two_checkpoints_of_one_label_are_two_rows_with_a_note(tmp_path: Path) -> None:
    """Runs written before labels said more: both labelled by the card's name alone."""
    a = native_run(tmp_path, "a", "ckpt/full", 4)
    b = native_run(tmp_path, "b", "ckpt/base", 1)
    agg, per_suite, libero = report(tmp_path)
    rows = [f"{CARD} [checkpoint=ckpt/full]", f"{CARD} [checkpoint=ckpt/base]"]
    assert sorted(agg.policies) == sorted(rows)
    assert agg.per_suite[(rows[0], SUITE)].successes == 8 and agg.per_suite[(rows[1], SUITE)].successes == 2
    assert not any("most recent run" in n for n in agg.notes)  # nothing was overridden
    for text in (per_suite, libero):
        assert all(r in text for r in rows), text
        note = next(line for line in text.splitlines() if f"runs labelled '{CARD}'" in line)
        assert f"'{rows[0]}' from run {a}" in note and f"'{rows[1]}' from run {b}" in note, note


def test_a_label_given_twice_to_different_seeds_and_servers_is_told_apart(tmp_path: Path) -> None:
    native_run(tmp_path, "a", "ckpt/full", 4, label="mine", policy_seed=1)
    native_run(tmp_path, "b", "ckpt/full", 3, label="mine", policy_seed=2, policy_identity="full-2500")
    agg, _, _ = report(tmp_path)
    assert agg.policies == ["mine [seed=1, identity=unrecorded]", "mine [seed=2, identity=full-2500]"]
    for i, port in enumerate((8000, 8001)):
        meta = {"gdbench": {"policy": "scripted"}}
        native_run(tmp_path / "srv", f"s{i}", "-", 2, label="remote", policy_adapter="remote",
                   params={"port": port}, policy_server={"url": f"ws://h:{port}", "metadata": meta})
    agg, _, _ = report(tmp_path / "srv")
    assert agg.policies == ["remote [port=8000]", "remote [port=8001]"]


def test_runs_of_one_policy_share_its_row(tmp_path: Path) -> None:
    """Its suites, a re-run (the latest wins, with a note) and a parameter that only says how it runs."""
    native_run(tmp_path, "a", "ckpt/full", 4)
    native_run(tmp_path, "b", "ckpt/full", 4, suite="libero_object")
    native_run(tmp_path, "c", "ckpt/full", 2, suite="libero_object", params={"threads": 4})
    agg, per_suite, _ = report(tmp_path)
    assert agg.policies == [CARD] and not agg.label_notes
    assert agg.per_suite[(CARD, "libero_object")].trials == 8  # one of the two runs' episodes each
    assert any("8 episodes of policy" in n and "most recent run" in n for n in agg.notes)
    assert "runs labelled" not in per_suite


def test_a_run_json_without_the_new_fields_still_reports(tmp_path: Path) -> None:
    run = native_run(tmp_path, "old", "ckpt/full", 3)
    meta = json.loads((run / "run.json").read_text())
    for key in ("policy_identity", "policy_server", "shard", "sources", "save_actions", "recording"):
        meta["config"].pop(key)
    (run / "run.json").write_text(json.dumps(meta))
    native_run(tmp_path, "new", "ckpt/full", 4, label=f"{CARD}@full-2500", policy_identity="full-2500")
    agg, per_suite, libero = report(tmp_path)
    assert agg.policies == [CARD, f"{CARD}@full-2500"]
    assert agg.per_suite[(CARD, SUITE)].successes == 6 and f"{CARD}@full-2500" in libero
    assert "runs labelled" not in per_suite


# ----------------------------------------------------------------------------- at run time


def test_a_resumed_run_keeps_its_label(tmp_path: Path) -> None:
    made = prepare_run(SUITE, "noop", tasks=["on_stove"], trials=1, workers=1, out=tmp_path, label="my noop")
    made.store.release()
    again = prepare_run(resume=made.store.run_dir, workers=1, out=tmp_path)
    again.store.release()
    assert again.config.policy == "my noop"
    assert json.loads((made.store.run_dir / "run.json").read_text())["config"]["policy"] == "my noop"
    with pytest.raises(GdbenchError, match="keeps its label.*drop label"):
        prepare_run(resume=made.store.run_dir, workers=1, out=tmp_path, label="other")
    plain = prepare_run(SUITE, "noop", tasks=["on_stove"], trials=1, workers=1, out=tmp_path)
    plain.store.release()
    assert plain.config.policy == "noop" and plain.config.policy_server == {} and plain.config.policy_identity == ""


def test_a_served_policy_is_labelled_by_its_name_and_server(tmp_path: Path) -> None:
    proc, port = start_server("--policy", "scripted", "--port", "0")
    try:
        made = prepare_run(SUITE, "remote", tasks=["on_stove"], trials=1, workers=1, out=tmp_path,
                           policy_args={"port": port})
        made.store.release()
        again = prepare_run(resume=made.store.run_dir, workers=1, out=tmp_path, policy_args={"port": port})
        again.store.release()
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=30)
    cfg = json.loads((made.store.run_dir / "run.json").read_text())["config"]
    assert cfg["policy"] == f"scripted@127.0.0.1:{port}" == again.config.policy
    assert cfg["policy_server"]["url"] == f"ws://127.0.0.1:{port}"
    assert cfg["policy_server"]["metadata"]["gdbench"]["policy"] == "scripted"


def test_label_is_a_documented_option_a_resume_refuses(tmp_path: Path) -> None:
    from click.testing import CliRunner

    from gdbench.cli import cli

    helped = CliRunner().invoke(cli, ["run", "--help"])
    assert "--label" in helped.output and "gaussiandream-native@full-2500" in helped.output
    p = CliRunner(mix_stderr=False).invoke(cli, ["run", "--resume", str(tmp_path), "--label", "x"])
    assert p.exit_code == 2 and "drop --label" in p.stderr, p.stderr


def test_runs_of_a_server_that_names_nothing_are_flagged_in_the_tables(tmp_path: Path) -> None:
    from gdbench.report.pipeline import tables_report

    eps = [ep(t, i, i < 2) for t in TASKS for i in range(4)]
    silent = {"url": "ws://gpu-box:8000", "metadata": {"reset_pose": [0.0]}, "verifiable": False}
    named = {"url": "ws://gpu-box:8001", "metadata": {"gdbench": {"policy": "pi05", "identity": "30000"}}}
    make_synthetic_run(tmp_path / "runs", "silent-run", "pi05@gpu-box:8000", SUITE, eps, policy_server=silent)
    make_synthetic_run(tmp_path / "runs", "named-run", "pi05@30000@gpu-box:8001", SUITE, eps, policy_server=named)
    text = tables_report([tmp_path / "runs"], tmp_path / "tables", ("md",), False, None).text
    assert "note: 1 run of a served policy whose server gave no identity (silent-run)" in text, text
    assert "named-run" not in text.split("note:")[-1]
