"""Modelled latency (gdbench run --latency-ms MS --execution sync|hold|async): real procedural scenes, the
scripted expert through its chunked interface, a real policy server on 127.0.0.1 for the committed prefix."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys

import numpy as np
import pytest
import servers

import gdbench
from gdbench.errors import SettingError
from gdbench.protocol.latency import Latency, delay_steps, lognormal_params, parse_latency
from gdbench.protocol.store import episode_actions_path

SUITE, TASK = "libero_spatial", "on_stove"
CHUNKED = {"chunk": 8, "replan_every": 1}  # the expert's action held for 8 steps, re-asked every step
CLI = [sys.executable, "-m", "gdbench.cli"]


def outcomes(run: gdbench.Run) -> list[tuple[int, bool, int, str, tuple[int, ...]]]:
    return sorted((r.trial, r.success, r.steps, r.final_state_hash, r.delay_steps) for r in run.records)


def test_latency_forms_and_their_errors(tmp_path) -> None:
    assert parse_latency("180", "hold") == Latency("180", "hold")
    assert parse_latency("fixed:180.0", "async").model == "180"
    assert not parse_latency("0", "async").active and not parse_latency("180", "sync").active
    assert parse_latency("lognormal: mean=180, p95=300", "hold").model == "lognormal:mean=180,p95=300"
    assert delay_steps(0, 20) == 0 and delay_steps(50, 20) == 1 and delay_steps(50.1, 20) == 2
    assert delay_steps(180, 20) == 4 and delay_steps(180, 80) == 15
    draws = parse_latency("lognormal:mean=180,p95=300", "hold").draws(1234)
    x = np.array([next(draws) for _ in range(40000)])
    assert abs(x.mean() - 180) < 3 and abs(np.percentile(x, 95) - 300) < 6  # the model's mean and p95
    again = parse_latency("lognormal:mean=180,p95=300", "hold").draws(1234)
    assert [next(again) for _ in range(5)] == list(x[:5])  # the same trial seed, the same latencies
    mu, sigma = lognormal_params(180, 300)
    assert np.isclose(np.exp(mu + sigma ** 2 / 2), 180) and np.isclose(np.exp(mu + 1.6448536269514722 * sigma), 300)
    for bad in ("-5", "soon", "lognormal:mean=180", "lognormal:mean=300,p95=180", "uniform:low=5,high=1",
                "gamma:k=2", "measured:" + str(tmp_path / "nowhere"), "nan"):
        with pytest.raises(SettingError, match="latency"):
            parse_latency(bad, "hold")
    with pytest.raises(SettingError, match="sync, hold, async"):
        parse_latency("180", "later")


def test_latency_zero_is_todays_protocol_bit_for_bit(tmp_path) -> None:
    runs = [gdbench.evaluate(suite=SUITE, tasks=[TASK], trials=2, workers=1, out=tmp_path, latency_ms=ms,
                             execution=mode) for ms, mode in ((None, None), ("0", "hold"), ("0", "async"),
                                                              ("180", "sync"))]
    base = outcomes(runs[0])
    assert all(r.success for r in runs[0].records)
    for run in runs[1:]:
        assert outcomes(run) == base
    assert json.loads((runs[1].run_dir / "run.json").read_text())["config"]["latency"] == {
        "model": "0", "execution": "hold"}


@pytest.mark.slow
def test_hold_and_async_repeat_on_any_worker_count_and_fall_with_latency(tmp_path) -> None:
    """The same episodes on 1 and 2 workers and on a rerun; a latency the expert's chunk covers keeps it
    succeeding under async, while hold (it stops every query) runs out of steps; the report pairs both
    curves with the policy's latency-0 run."""
    def go(mode: str, workers: int) -> gdbench.Run:
        return gdbench.evaluate(suite=SUITE, tasks=[TASK], trials=2, workers=workers, out=tmp_path,
                                policy_args=CHUNKED, latency_ms="uniform:low=20,high=80", execution=mode)

    for mode in ("hold", "async"):
        one, two, again = go(mode, 1), go(mode, 2), go(mode, 1)
        assert outcomes(one) == outcomes(two) == outcomes(again)
        assert all(set(r.delay_steps) <= {1, 2} and len(r.delay_steps) == len(r.query_ms) for r in one.records)
        assert all(r.latency_ms and all(20 <= ms <= 80 for ms in r.latency_ms) for r in one.records)
        if mode == "hold":
            assert not any(r.success for r in one.records)  # a hold every step: out of time
        else:
            assert all(r.success for r in one.records)
    meta = json.loads((one.run_dir / "run.json").read_text())
    assert meta["queries"]["latency_ms"]["count"] == sum(len(r.latency_ms) for r in one.records)
    assert 20 <= meta["queries"]["latency_ms"]["p50"] <= 80
    gdbench.evaluate(suite=SUITE, tasks=[TASK], trials=2, workers=1, out=tmp_path, policy_args=CHUNKED)
    p = subprocess.run([*CLI, "report", "latency", "--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "lat")],
                       capture_output=True, text=True, timeout=300, check=False)
    assert p.returncode == 0, p.stderr
    rows = list(csv.DictReader((tmp_path / "lat" / "latency.csv").open()))
    assert [r["execution"] for r in rows] == ["sync"] + ["async"] * 3 + ["hold"] * 3  # one curve per mode
    assert {(r["execution"], r["successes"], r["vs_0_delta"], r["pairs_both_0only_thisonly_neither"])
            for r in rows} == {("sync", "2", "", ""), ("async", "2", "+0.000", "2/0/0/0"),
                               ("hold", "0", "-1.000", "0/2/0/0")}
    assert (tmp_path / "lat" / "latency.svg").read_text().lstrip().startswith("<?xml")
    assert "| hold | uniform:low=20,high=80 |" in p.stdout


@pytest.mark.slow
def test_a_resume_keeps_its_latency_and_measured_replays_a_runs_query_times(tmp_path) -> None:
    run = gdbench.evaluate(suite=SUITE, tasks=[TASK], trials=1, workers=1, out=tmp_path, policy_args=CHUNKED,
                           latency_ms="100", execution="async")
    with pytest.raises(SettingError, match="keeps its latency"):
        gdbench.evaluate(resume=run.run_dir, latency_ms="200", execution="async")
    with pytest.raises(SettingError, match="keeps its latency"):
        gdbench.evaluate(resume=run.run_dir, latency_ms="100", execution="hold")
    assert gdbench.evaluate(resume=run.run_dir, latency_ms="100", execution="async").config == run.config
    measured = parse_latency(f"measured:{run.run_id}", "async", base=tmp_path)
    recorded = [ms for r in run.records for ms in r.query_ms]
    assert sorted(round(x, 3) for x in recorded) == list(measured.samples_ms)
    assert all(next(measured.draws(7)) in measured.samples_ms for _ in range(3))
    replayed = gdbench.evaluate(suite=SUITE, tasks=[TASK], trials=1, workers=1, out=tmp_path, policy_args=CHUNKED,
                                latency_ms=f"measured:{run.run_dir}", execution="async")
    assert json.loads((replayed.run_dir / "run.json").read_text())["config"]["latency"]["samples_ms"] == list(
        measured.samples_ms)


LOGGED = '''
import json
import numpy as np
from gdbench.policies.expert import ScriptedExpert


class Logged(ScriptedExpert):
    """The chunked scripted expert, writing down what each query told it of the time it takes."""

    def __init__(self, log, **kw):
        super().__init__(**kw)
        self.log = log

    def act(self, obs):
        d, c = obs.get("gdbench/delay_steps"), obs.get("gdbench/committed_actions")
        with open(self.log, "a") as f:
            f.write(json.dumps({"d": None if d is None else int(d),
                                "c": None if c is None else np.asarray(c).tolist()}) + "\\n")
        return super().act(obs)


def make(log, chunk=6, replan_every=2):
    return Logged(log, chunk=chunk, replan_every=replan_every)
'''


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["async", "hold"])
def test_a_served_policy_is_told_the_committed_prefix_the_env_then_executes(tmp_path, mode) -> None:
    (tmp_path / "latpolicy.py").write_text(LOGGED)
    log = tmp_path / f"{mode}.jsonl"
    env = {k: v for k, v in os.environ.items() if not k.startswith("GDBENCH_")}
    env["PYTHONPATH"] = str(tmp_path)
    proc, port = servers.start_server("--policy", "latpolicy:make", "--policy-arg", f"log={log}",
                                      "--port", "0", env=env)
    try:
        p = subprocess.run([*CLI, "run", "--suite", SUITE, "--task", TASK, "--trials", "1", "--workers", "1",
                            "--policy", "remote", "--policy-arg", f"port={port}", "--out", str(tmp_path),
                            "--latency-ms", "uniform:low=20,high=210", "--execution", mode],
                           capture_output=True, text=True, env=env, timeout=600, check=False)
        assert p.returncode == 0, p.stderr
    finally:
        proc.terminate()
        proc.communicate(timeout=30)
    assert f"{mode} execution" in p.stdout
    run = gdbench.load_run(next((tmp_path / "runs").iterdir()))
    (result,) = run.records
    executed = np.load(episode_actions_path(run.run_dir, *result.key))["actions"]
    told = [json.loads(line) for line in log.read_text().splitlines()]
    assert [t["d"] for t in told] == list(result.delay_steps) and len(told) == result.policy_calls
    t, n, holds = 0, 2, 0
    for q in told:
        d = q["d"]
        committed = np.array(q["c"]).reshape(d, 7)
        ran = executed[t:t + d]  # what ran while the query was in flight (cut by the episode's end)
        np.testing.assert_array_equal(committed[:len(ran)], ran)
        held = np.all(committed[:, :6] == 0, axis=1)
        assert mode == "async" or held.all()  # hold: the robot holds still, its gripper kept
        holds += int(held.sum())
        t += max(n, d) if mode == "async" else d + n
    assert t >= len(executed) and holds > 0
