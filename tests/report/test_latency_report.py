"""`gdbench report latency` on stored runs: curves per execution mode paired with the latency-0 run; a run
that has stored no episode yet is left out instead of breaking the report."""

from __future__ import annotations

import csv
from pathlib import Path

from gdbench.protocol.latency import Latency
from gdbench.protocol.results import EpisodeResult
from gdbench.report.latency import write_latency_report
from tests.synthetic_runs import make_synthetic_run

TRIALS = 4


def eps(successes: int) -> list[EpisodeResult]:
    return [EpisodeResult(suite="s", suite_version="1", task="t", trial=i, seed=i, init_state_hash="h", policy="p",
                          policy_seed=0, success=i < successes, steps=10) for i in range(TRIALS)]


def test_curves_pair_with_latency_zero_and_skip_a_run_without_episodes(tmp_path: Path) -> None:
    make_synthetic_run(tmp_path, "sync", "p", "s", eps(4))
    make_synthetic_run(tmp_path, "async-100", "p", "s", eps(3), latency=Latency("100", "async"))
    empty = make_synthetic_run(tmp_path, "async-200", "p", "s", eps(0), latency=Latency("200", "async"))
    (empty / "episodes.jsonl").write_text("")  # started, nothing stored yet
    text, written = write_latency_report([tmp_path / "runs"], tmp_path / "out")
    rows = list(csv.DictReader((tmp_path / "out" / "latency.csv").open()))
    assert [(r["execution"], r["latency"], r["successes"], r["trials"]) for r in rows] == [
        ("sync", "0 ms", "4", "4"), ("async", "100 ms", "3", "4")], rows
    assert rows[1]["pairs_both_0only_thisonly_neither"] == "3/1/0/0" and rows[1]["vs_0_delta"] == "-0.250"
    assert "async-200" not in text and all(p.is_file() for p in written)
