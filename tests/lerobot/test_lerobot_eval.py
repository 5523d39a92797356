"""LeRobot in both directions, on real scenes: the ``lerobot`` card on an official suite and on
Meta-World, gdbench's corner2_lerobot view against LeRobot's own Meta-World env, and gdbench's suites
inside ``lerobot-eval`` (the ``lerobot_env_gdbench`` plugin) playing the very episodes gdbench plays."""

from __future__ import annotations

import json
import os
import subprocess
import textwrap

import numpy as np
import pytest
from lerobot_helpers import make_checkpoint

import gdbench
from gdbench.families import family_of, open_task
from gdbench.policies.conventions import get_convention
from gdbench.policies.lerobot import child_env, lerobot_python


@pytest.fixture(scope="module")
def act_libero(tmp_path_factory: pytest.TempPathFactory):
    return make_checkpoint(tmp_path_factory.mktemp("ckpt") / "act_libero", "libero", image_size=256)


def test_an_official_episode_through_the_card(act_libero, tmp_path) -> None:
    task = "pick_up_the_butter_and_place_it_in_the_basket"
    run = gdbench.evaluate("official_libero_object", "lerobot", policy_args={"path": str(act_libero)},
                           tasks=[task], trials=1, workers=1, out=tmp_path)
    (rec,) = run.records
    assert rec.error is None and rec.steps == run.config.settle_steps + 280 and not rec.success
    assert run.config.policy_checkpoint["type"] == "act"
    assert run.config.observation["image_size"] == 256


def test_a_metaworld_episode_through_the_card(tmp_path) -> None:
    ckpt = make_checkpoint(tmp_path / "act_mw", "metaworld", image_size=96)
    run = gdbench.evaluate("metaworld_mt10", "lerobot", policy_args={"path": str(ckpt)}, tasks=["reach"], trials=1,
                           workers=1, out=tmp_path / "res")
    (rec,) = run.records
    assert rec.error is None and rec.steps > 0
    assert run.config.observation["convention"]["name"] == "lerobot_metaworld"
    assert run.config.observation["cameras"] == ["corner2_lerobot"]


LEROBOT_MW = textwrap.dedent('''
    import sys, numpy as np
    from lerobot.envs.metaworld import MetaworldEnv
    env = MetaworldEnv("reach-v3", obs_type="pixels_agent_pos")
    obs, _ = env.reset(seed=5)
    np.savez(sys.argv[1], img=obs["pixels"], pos=obs["agent_pos"], rv=env._env._last_rand_vec)
''')


def test_corner2_lerobot_is_the_view_lerobots_metaworld_env_gives(tmp_path) -> None:
    out = tmp_path / "lerobot.npz"
    env = {**child_env(), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "osmesa")}
    subprocess.run([str(lerobot_python()), "-c", LEROBOT_MW, str(out)], check=True, env=env, timeout=300,
                   capture_output=True)
    theirs = np.load(out)
    spec, states = open_task("metaworld_mt10", "reach")
    ours = family_of(spec).build_env(spec, init_states=states, cameras=("corner2_lerobot",), image_size=480)
    try:
        ours.restore_trial({"state": theirs["rv"]})  # LeRobot's draw of the scene, in gdbench's env
        sent = get_convention("lerobot_metaworld").encode(ours.observe(("corner2_lerobot",)))
    finally:
        ours.close()
    assert np.array_equal(sent["observation.state"], theirs["pos"])
    same = (sent["observation.image"] == theirs["img"]).mean()
    # metaworld 3.1.1 here, 3.0.0 there, one MuJoCo: all but a few edge pixels agree (a flip or another
    # camera pose agrees on under 20%)
    assert same > 0.99, same


def _lerobot_eval(ckpt, out, task, n, log, batch=1):
    cmd = [str(lerobot_python().parent / "lerobot-eval"), "--env.type=gdbench", "--env.suite=libero_object",
           f"--env.task={task}", "--env.image_size=128", f"--env.episodes_log={log}", f"--policy.path={ckpt}",
           "--policy.device=cpu", f"--eval.n_episodes={n}", f"--eval.batch_size={batch}", f"--output_dir={out}"]
    env = {**child_env(), "OMP_NUM_THREADS": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "osmesa")}
    return subprocess.run(cmd, check=False, capture_output=True, text=True, env=env, timeout=1800)


@pytest.mark.timeout(1800)  # two lerobot-eval episodes and two gdbench ones: minutes idle, more on a loaded machine
def test_lerobot_eval_plays_gdbenchs_trials_as_gdbench_does(tmp_path) -> None:
    ckpt = make_checkpoint(tmp_path / "act", "libero", image_size=128)
    log = tmp_path / "episodes.jsonl"
    done = _lerobot_eval(ckpt, tmp_path / "eval", "butter", 2, log)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "'pc_success': 0.0" in done.stderr + done.stdout and "'n_episodes': 2" in done.stderr + done.stdout
    theirs = [json.loads(line) for line in log.read_text().splitlines()]
    assert [e["trial"] for e in theirs] == [0, 1]  # episode i is frozen trial i
    run = gdbench.evaluate("libero_object", "lerobot", policy_args={"path": str(ckpt)}, tasks=["butter"], trials=2,
                           workers=1, out=tmp_path / "res")
    ours = {r.trial: r for r in run.records}
    for e in theirs:
        r = ours[e["trial"]]
        assert e["init_state_hash"] == r.init_state_hash
        # the same policy on the same frozen scene: the same actions, so the same final simulator state
        assert (e["success"], e["steps"], e["final_state_hash"]) == (r.success, r.steps, r.final_state_hash)


def test_lerobot_eval_names_gdbenchs_tasks_when_one_is_unknown(tmp_path) -> None:
    ckpt = make_checkpoint(tmp_path / "act", "libero", image_size=64)
    done = _lerobot_eval(ckpt, tmp_path / "eval", "no_such_task", 1, tmp_path / "log.jsonl")
    assert done.returncode != 0
    assert "no_such_task" in done.stderr and "butter" in done.stderr  # gdbench's unknown-task error, with choices
