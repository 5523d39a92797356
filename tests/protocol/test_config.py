"""The typed run configuration: what run.json stores is what every reader reads back."""

from __future__ import annotations

import pytest

from gdbench.errors import StoreError
from gdbench.protocol.config import Recording, RunConfig, SuiteProtocol


def _config(**kw) -> RunConfig:
    base = {"suite": "libero_spatial", "suite_version": "3", "tasks": ("on_stove", "table_center"), "trials": 5,
                "policy": "mine", "policy_card": "scripted", "policy_adapter": "scripted", "policy_params": {"noise": 0.1},
                "policy_seed": 7, "workers": 2, "settle_steps": 10, "max_steps": {"on_stove": 220, "table_center": 220}, "batch": 1,
                "observation": {"convention": {"name": "gdbench"}, "replan_every": 4},
                "protocol": SuiteProtocol(50, ("on_stove", "table_center"), ("A",), {"on_stove": "A"}),
                "recording": Recording("failures", 3, "none")}
    base.update(kw)
    return RunConfig(**base)


def test_round_trip_is_exact() -> None:
    cfg = _config()
    d = cfg.to_json()
    assert d["tasks"] == ["on_stove", "table_center"] and d["protocol"]["tasks"] == ["on_stove", "table_center"]
    assert d["recording"] == {"video": "failures", "video_max": 3, "record": "none"}
    assert RunConfig.from_json(d) == cfg
    assert cfg.replan_every == 4


def test_older_runs_read_back_with_defaults() -> None:
    d = _config().to_json()
    for key in ("protocol", "recording", "batch"):
        d.pop(key)
    cfg = RunConfig.from_json(d)
    assert cfg.protocol is None and cfg.recording == Recording() and cfg.batch == 1
    assert RunConfig.from_json(cfg.to_json()) == cfg


def test_malformed_config_is_a_store_error_naming_the_file() -> None:
    with pytest.raises(StoreError, match=r"runs/x/run.json: not a gdbench run configuration \(KeyError"):
        RunConfig.from_json({"policy": "p"}, "runs/x/run.json")
    with pytest.raises(ValueError, match="video must be one of none, failures, all"):
        Recording(video="sometimes")
    with pytest.raises(ValueError, match="trials, batch and workers must be positive"):
        _config(trials=0)
