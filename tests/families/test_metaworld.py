"""Meta-World suites through the same harness: suite files, frozen trials, Gymnasium envs, the
package's own experts and the random policy through the CLI, clear errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gdbench.families.gym as reg
from gdbench.errors import SuiteFileError
from gdbench.families import load_suite
from gdbench.families.init_states import verify_suite_states
from gdbench.paths import REPO_DIR
from gdbench.sim.metaworld_env import MetaWorldTaskEnv, sample_rand_vec

CLI = [sys.executable, "-m", "gdbench.cli"]


def gdbench(*args: str) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("GDBENCH_")}
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=600, env=env, cwd=REPO_DIR,
                          check=False)


def _outcomes(out: Path) -> dict[tuple[str, int], tuple]:
    (run_dir,) = [p for p in (out / "runs").iterdir() if p.is_dir()]
    eps = [json.loads(x) for x in (run_dir / "episodes.jsonl").read_text().splitlines()]
    return {(e["task"], e["trial"]): (e["success"], e["steps"], e["final_state_hash"], e["init_state_hash"])
            for e in eps}


def test_suites_list_the_packages_tasks() -> None:
    mt10, mt50 = load_suite("metaworld_mt10"), load_suite("metaworld_mt50")
    assert mt10.family == mt50.family == "metaworld"
    assert len(mt10.tasks) == 10 and len(mt50.tasks) == 50
    assert {t.env for t in mt10.tasks} <= {t.env for t in mt50.tasks}
    assert mt10.task("pick_place").env == "pick-place-v3" and mt10.max_steps == 500


def test_frozen_trials_verify_and_come_from_the_packages_sampling() -> None:
    suite = load_suite("metaworld_mt10")
    assert verify_suite_states(suite) == []
    env = reg.make_env("metaworld_mt10", "push")
    from gdbench.seeding import trial_seed

    np.testing.assert_array_equal(env.init_states[3], sample_rand_vec("push-v3", trial_seed("metaworld_mt10", "push", 3)))
    assert len({tuple(v) for v in env.init_states}) == 50  # 50 different configurations
    env.close()


@pytest.mark.parametrize("task", ["reach", "drawer_open"])
def test_registered_envs_pass_the_checker(task: str) -> None:
    reg.register_envs()
    env = gym.make(f"gdbench/metaworld_mt10-{task}-v0", cameras=("corner",), image_size=64)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(options={"trial": 2})
    assert obs["state"].shape == (39,) and obs["corner_image"].shape == (64, 64, 3)
    assert obs["corner_image"].std() > 1.0  # a real render
    assert info["trial"] == 2 and info["success"] is False
    obs, _, _, truncated, info = env.step(np.zeros(4, dtype=np.float32))
    assert set(info["subgoals"]) == {"success"} and not truncated
    env.close()


def test_cameras_only_when_asked() -> None:
    spec = load_suite("metaworld_mt10").task("reach")
    env = MetaWorldTaskEnv(spec, init_states=reg.make_env("metaworld_mt10", "reach").init_states)
    env.restore_trial({"trial": 0})
    assert set(env.observe()) == {"state", "instruction"}
    assert env.observe(("gripperPOV",))["gripperPOV_image"].shape == (128, 128, 3)
    with pytest.raises(ValueError, match="a budget|must have 4 values"):
        env.advance(np.zeros(7))
    env.close()


def test_expert_solves_trials_same_for_any_worker_count(tmp_path: Path) -> None:
    args = ["run", "--suite", "metaworld_mt10", "--task", "reach", "--task", "drawer_open", "--task", "pick_place",
            "--policy", "metaworld-expert", "--trials", "4"]
    p = gdbench(*args, "--workers", "1", "--out", str(tmp_path / "w1"))
    q = gdbench(*args, "--workers", "2", "--out", str(tmp_path / "w2"))
    assert p.returncode == 0 and q.returncode == 0, p.stderr + q.stderr
    w1 = _outcomes(tmp_path / "w1")
    assert len(w1) == 12 and sum(v[0] for v in w1.values()) >= 11
    assert w1 == _outcomes(tmp_path / "w2")
    assert all(v[1] < 500 for v in w1.values() if v[0])  # success ends the episode


def test_random_policy_stays_low(tmp_path: Path) -> None:
    p = gdbench("run", "--suite", "metaworld_mt10", "--task", "pick_place", "--task", "peg_insert_side",
                "--policy", "random", "--trials", "3", "--workers", "2", "--out", str(tmp_path))
    assert p.returncode == 0, p.stderr
    eps = _outcomes(tmp_path)
    assert sum(v[0] for v in eps.values()) == 0 and all(v[1] == 500 for v in eps.values())


def test_wrong_policy_or_suite_is_a_clear_error(tmp_path: Path) -> None:
    p = gdbench("run", "--suite", "metaworld_mt10", "--task", "reach", "--trials", "1", "--policy", "pi0",
                "--out", str(tmp_path))
    assert p.returncode == 2 and "Traceback" not in p.stderr
    q = gdbench("run", "--suite", "libero_spatial", "--task", "on_stove", "--trials", "1",
                "--policy", "metaworld-expert", "--out", str(tmp_path))
    # the expert says which families it acts in: refused before any episode, not one error per episode
    assert q.returncode == 2 and "Traceback" not in q.stderr
    assert "acts in the metaworld suite family, not in 'libero'" in q.stderr


def test_suite_file_mistakes(tmp_path: Path) -> None:
    bad = tmp_path / "mw.toml"
    bad.write_text('[suite]\nname = "mw"\nversion = "1"\nfamily = "metaworld"\nmax_steps = 500\n'
                   '[[tasks]]\nname = "reach"\nenv = "reach-v2"\ninstruction = "reach"\n')
    with pytest.raises(SuiteFileError, match=r"unknown Meta-World env 'reach-v2' \(did you mean 'reach-v3'\?\)"):
        load_suite(bad)
    bad.write_text('[suite]\nname = "mw"\nversion = "1"\nfamily = "metaworl"\nmax_steps = 500\n')
    with pytest.raises(SuiteFileError, match="unknown family 'metaworl' \\(did you mean 'metaworld'\\?\\)"):
        load_suite(bad)


def test_replay_of_a_metaworld_episode(tmp_path: Path) -> None:
    p = gdbench("run", "--suite", "metaworld_mt10", "--task", "reach", "--policy", "metaworld-expert", "--trials", "1",
                "--workers", "1", "--out", str(tmp_path))
    assert p.returncode == 0, p.stderr
    (run_dir,) = [d for d in (tmp_path / "runs").iterdir() if d.is_dir()]
    q = gdbench("replay", str(run_dir), "--task", "reach", "--trial", "0", "--out", str(tmp_path / "r.rrd"))
    assert q.returncode == 0, q.stderr
    assert "identical to the stored episode" in q.stdout and (tmp_path / "r.rrd").stat().st_size > 0
