"""Success tables say which rows are checkpoints trained here, by what and on what budget (issue 34:
"the learned baselines beside the paper's rows, labelled as trained here with their budget")."""

from __future__ import annotations

import json
from pathlib import Path

from gdbench.protocol.results import EpisodeResult
from gdbench.protocol.store import RUN_FILE
from gdbench.report.load import trained_here
from gdbench.report.pipeline import tables_report
from tests.synthetic_runs import make_synthetic_run

LEROBOT = {"variant": "lerobot:act", "action_steps": 3000, "batch": 32, "samples": 96000, "stage1_steps": 0,
           "wall_time_s": 7560.0, "device": "cpu", "seed": 1, "data": [{"demos": 50}, {"demos": 50}]}
NATIVE = {"variant": "full", "action_steps": 3000, "batch": 32, "samples": 96000, "stage1_steps": 750,
          "wall_time_s": 40.0, "device": "cuda", "seed": 0, "data": []}


def test_a_provenance_reads_as_who_trained_it_and_its_budget() -> None:
    assert trained_here(LEROBOT) == ("trained here by LeRobot's lerobot-train (lerobot:act): 3,000 steps x batch 32 "
                                     "(96,000 samples), 2.1 h on cpu, 100 demos, seed 1")
    assert trained_here(NATIVE) == ("trained here by gdbench's native trainer (full): 3,000 steps x batch 32 (96,000 "
                                    "samples) + 750 Stage I steps, 40 s on cuda, seed 0")
    assert trained_here(None) == "" and trained_here({}) == ""


def _ep(task: str, trial: int, success: bool) -> EpisodeResult:
    return EpisodeResult("official_libero_object", "1", task, trial, seed=trial, init_state_hash=f"{task}{trial}",
                         policy="x", policy_seed=0, success=success, steps=100)


def test_tables_note_the_rows_trained_here(tmp_path: Path) -> None:
    eps = [_ep("t1", i, i % 2 == 0) for i in range(4)]
    act = make_synthetic_run(tmp_path / "runs", "act-run", "grid:act", "official_libero_object", eps)
    make_synthetic_run(tmp_path / "runs", "other-run", "pi05", "official_libero_object", eps)
    meta = json.loads((act / RUN_FILE).read_text())
    meta["provenance"] = LEROBOT
    (act / RUN_FILE).write_text(json.dumps(meta))
    rep = tables_report([tmp_path / "runs"], tmp_path / "out", ("md",), False, None)
    note = "grid:act: trained here by LeRobot's lerobot-train (lerobot:act): 3,000 steps x batch 32"
    assert note in rep.text
    assert "pi05: trained here" not in rep.text  # a run without provenance is not said to be trained here
    assert any(note in p.read_text() for p in rep.written if p.suffix == ".md")  # the written tables say it too
