"""``gdbench run --until-decided RUN_A``: a real run of a noisy scripted expert against a finished
(synthetic) all-success run A stops scheduling trials once the sequential test decides, and records it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from gdbench.cli import cli
from gdbench.protocol.results import EpisodeResult
from tests.synthetic_runs import make_synthetic_run


def test_run_until_decided_stops_early_and_records_the_decision(tmp_path: Path) -> None:
    task = "between_plate_ramekin"
    a = make_synthetic_run(tmp_path, "A", "expert", "libero_spatial", [
        EpisodeResult(suite="libero_spatial", suite_version="1", task=task, trial=i, seed=i, init_state_hash="",
                      policy="scripted", policy_seed=0, success=True, steps=50) for i in range(9)])
    res = CliRunner().invoke(cli, ["run", "--suite", "libero_spatial", "--task", task, "--trials", "9", "--workers",
                                   "1", "--policy-arg", "noise=1.5", "--out", str(tmp_path), "--run-id", "B",
                                   "--until-decided", str(a), "--stopping", "block=3"])
    assert res.exit_code == 0, res.output
    # a 100% baseline: an only-A pair adds log 1.9 to the test, six reach log 32; blocks of 3 -> 6 of 9 trials run
    assert "decision: A better after 6 of 9 pairs (6 only A, 0 only B)" in res.output
    assert "ran 6 of 9 trials: 3 saved" in res.output
    meta = json.loads((tmp_path / "runs" / "B" / "run.json").read_text())
    rule = meta["until_decided"]
    assert (rule["decision"], rule["pairs_used"], rule["trials_run"], rule["trials_saved"]) == ("A better", 6, 6, 3)
    assert rule["run_a"] == str(a) and rule["alpha"] == 0.05 and rule["block_trials"] == 3
    lines = (tmp_path / "runs" / "B" / "episodes.jsonl").read_text().splitlines()
    assert sorted(json.loads(x)["trial"] for x in lines) == list(range(6))
    # resumed without the rule, the rest of the plan runs and run.json says so beside the decision
    res = CliRunner().invoke(cli, ["run", "--resume", str(tmp_path / "runs" / "B"), "--workers", "1"])
    assert res.exit_code == 0, res.output
    assert "resuming" in res.output and "6 episodes already done" in res.output
    lines = (tmp_path / "runs" / "B" / "episodes.jsonl").read_text().splitlines()
    assert sorted(json.loads(x)["trial"] for x in lines) == list(range(9))
    rule = json.loads((tmp_path / "runs" / "B" / "run.json").read_text())["until_decided"]
    assert (rule["decision"], rule["pairs_used"], rule["trials_run"], rule["trials_saved"]) == ("A better", 6, 9, 0)
    assert rule["resumed_after_decision"] is True
    bad = CliRunner().invoke(cli, ["run", "--suite", "libero_spatial", "--task", task, "--trials", "9", "--out",
                                   str(tmp_path), "--run-id", "C", "--until-decided", str(tmp_path / "nope")])
    assert bad.exit_code == 2 and not (tmp_path / "runs" / "C").exists()


def test_evaluate_until_decided_from_python(tmp_path: Path) -> None:
    from gdbench.api import evaluate
    from gdbench.errors import SettingError

    task = "between_plate_ramekin"
    a = make_synthetic_run(tmp_path, "A", "expert", "libero_spatial", [
        EpisodeResult(suite="libero_spatial", suite_version="1", task=task, trial=i, seed=i, init_state_hash="",
                      policy="scripted", policy_seed=0, success=True, steps=50) for i in range(9)])
    run = evaluate("libero_spatial", tasks=[task], trials=9, workers=1, policy_args={"noise": 1.5}, out=tmp_path,
                   run_id="B", until_decided=a, stopping={"block_trials": 3})
    assert sorted(r.trial for r in run.records) == list(range(6))  # decided after two blocks of three
    rule = json.loads((run.run_dir / "run.json").read_text())["until_decided"]
    assert (rule["decision"], rule["trials_saved"]) == ("A better", 3)
    with pytest.raises(SettingError, match="until_decided"):
        evaluate("libero_spatial", tasks=[task], trials=9, out=tmp_path, run_id="C", stopping={"alpha": 0.1})
