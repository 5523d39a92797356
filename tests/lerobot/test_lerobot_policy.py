"""The ``lerobot`` card: a LeRobot checkpoint loaded by LeRobot's own code in its own interpreter.

Real parts throughout: a randomly initialised ACT saved by LeRobot (config, weights, processors), the
worker in ``.venv-lerobot``, a real procedural LIBERO-style episode, and the pipe's frames across numpy 1
and numpy 2.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from lerobot_helpers import make_checkpoint, sha256

import gdbench
from gdbench.errors import PolicySetupError
from gdbench.policies import pipe
from gdbench.policies.conventions import get_convention
from gdbench.policies.lerobot import LeRobotPolicy, choose_layout
from gdbench.policies.registry import load_card, make_policy


@pytest.fixture(scope="module")
def act_libero(tmp_path_factory: pytest.TempPathFactory):
    return make_checkpoint(tmp_path_factory.mktemp("ckpt") / "act_libero", "libero", image_size=128)


def test_frames_round_trip_arrays_without_numpy_pickles() -> None:
    import io

    value = {"a": np.arange(6, dtype=np.float32).reshape(2, 3), "s": "text", "n": np.int64(3),
             "l": [np.zeros((2, 2, 3), np.uint8), 1.5]}
    buf = io.BytesIO()
    pipe.write_frame(buf, value)
    assert b"numpy" not in buf.getvalue()  # no numpy object is pickled: numpy 1 and 2 read each other's frames
    buf.seek(0)
    back = pipe.read_frame(buf)
    assert back["a"].dtype == np.float32 and np.array_equal(back["a"], value["a"])
    assert back["s"] == "text" and back["n"] == 3 and back["l"][0].shape == (2, 2, 3) and back["l"][1] == 1.5


def test_lerobot_conventions_encode_as_lerobots_envs() -> None:
    raw = np.arange(4 * 4 * 3, dtype=np.uint8).reshape(4, 4, 3)
    obs = {"agentview_image": raw, "robot0_eye_in_hand_image": raw, "state": np.arange(8.0), "instruction": "go"}
    out = get_convention("lerobot_libero").encode(obs)
    assert set(out) == {"observation.images.image", "observation.images.image2", "observation.state", "task"}
    assert np.array_equal(out["observation.images.image"], raw[::-1, ::-1])  # LiberoProcessorStep's flip of H, W
    mw = get_convention("lerobot_metaworld").encode({"corner2_lerobot_image": raw, "state": np.arange(39.0),
                                                      "instruction": "reach"})
    assert np.array_equal(mw["observation.image"], raw[:, ::-1])
    assert np.array_equal(mw["observation.state"], np.arange(4.0))  # agent_pos: hand xyz and gripper


def test_auto_layout_is_the_one_that_gives_every_feature() -> None:
    libero = {"observation.images.image": {}, "observation.state": {}}
    assert choose_layout("auto", libero, {}) == "libero"
    assert choose_layout("auto", {"observation.image": {}, "observation.state": {}}, {}) == "metaworld"
    with pytest.raises(PolicySetupError, match="no layout gives"):
        choose_layout("auto", {"observation.images.front": {}}, {})
    assert choose_layout("auto", {"observation.images.front": {}}, {"agentview": "observation.images.front"}) \
        == "libero"
    with pytest.raises(PolicySetupError, match="valid|not one of"):
        choose_layout("kitchen", libero, {})


def test_card_loads_the_checkpoint_through_lerobot(act_libero) -> None:
    policy = make_policy(load_card("lerobot").with_overrides({"path": str(act_libero)}))
    try:
        req = policy.requirements
        assert req.convention == "lerobot_libero" and req.cameras == ("agentview", "robot0_eye_in_hand")
        assert req.image_size == 128 and req.replan_every == 10  # ACT's n_action_steps: one query, its queue
        assert policy.checkpoint["type"] == "act"
        assert policy.checkpoint["weights_sha256"] == sha256(act_libero / "model.safetensors")
        assert policy.checkpoint["versions"]["lerobot"] == "0.6.1"
        from gdbench.policies.base import TaskInfo

        policy.reset(TaskInfo("libero_object", "butter", "pick up the butter", (), seed=3))
        rng = np.random.default_rng(0)
        obs = {"observation.images.image": rng.integers(0, 255, (128, 128, 3), dtype=np.uint8),
               "observation.images.image2": rng.integers(0, 255, (128, 128, 3), dtype=np.uint8),
               "observation.state": rng.normal(size=8), "task": "pick up the butter"}
        a = policy.act(obs)
        assert a.shape == (10, 7) and np.all(np.isfinite(a))
        policy.reset(TaskInfo("libero_object", "butter", "pick up the butter", (), seed=3))
        assert np.array_equal(policy.act(obs), a)  # reset clears its action queue: the same chunk again
    finally:
        policy.close()


def test_a_procedural_episode_records_the_checkpoint(act_libero, tmp_path) -> None:
    run = gdbench.evaluate("libero_object", "lerobot", policy_args={"path": str(act_libero)}, tasks=["butter"],
                           trials=1, workers=1, out=tmp_path)
    (rec,) = run.records
    acted = rec.steps - run.config.settle_steps  # steps counts the settle steps too
    assert rec.error is None and acted > 0 and rec.policy_calls == -(-acted // 10)  # one query a chunk of 10
    meta = json.loads((run.run_dir / "run.json").read_text())["config"]
    assert meta["policy_checkpoint"]["weights_sha256"] == sha256(act_libero / "model.safetensors")
    assert meta["observation"]["convention"]["name"] == "lerobot_libero"
    assert run.config.policy.startswith("lerobot@act-")


def test_a_wrong_mapping_names_what_the_policy_wants_and_what_the_suite_offers(tmp_path) -> None:
    ckpt = make_checkpoint(tmp_path / "front", "libero", image_size=64, image_keys=("observation.images.front",))
    with pytest.raises(PolicySetupError) as e:
        LeRobotPolicy(path=str(ckpt), layout="libero")
    msg = str(e.value)
    assert "observation.images.front" in msg and "observation.images.image" in msg
    # through the CLI: a usage error (exit 2) with the same names, no traceback
    out = subprocess.run([sys.executable, "-m", "gdbench.cli", "run", "--suite", "libero_object", "--task", "butter",
                          "--policy", "lerobot", "--policy-arg", f'path="{ckpt}"', "--policy-arg", 'layout="libero"',
                          "--trials", "1", "--out", str(tmp_path / "res")], check=False, capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 2, out.stderr
    assert "observation.images.front" in out.stderr and "Traceback" not in out.stderr
    # the declared rename makes it fit
    policy = LeRobotPolicy(path=str(ckpt), features={"agentview": "observation.images.front"})
    try:
        assert policy.requirements.cameras == ("agentview",) and policy.requirements.image_size == 64
    finally:
        policy.close()


def test_a_folder_that_is_no_checkpoint_is_a_clear_error(tmp_path) -> None:
    with pytest.raises(PolicySetupError, match="not a LeRobot checkpoint folder"):
        LeRobotPolicy(path=str(tmp_path))
    with pytest.raises(PolicySetupError, match="not a folder"):
        LeRobotPolicy(path=str(tmp_path / "missing"))
