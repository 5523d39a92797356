"""`gdbench demos` and `gdbench sidecars` on a real scene: layout, separation from the frozen
trials, resuming, the demo replaying to success, and the sidecars of a real episode."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from gdbench.demos.record import record_task_demos
from gdbench.demos.sidecars import pending_sidecars
from gdbench.errors import GdbenchError, SettingError
from gdbench.families import load_suite
from gdbench.families.init_states import load_task_states
from gdbench.paths import REPO_DIR
from gdbench.sim.env import GdbenchEnv
from gdbench.sim.scene import state_hash

TASK = load_suite("libero_spatial").task("on_stove")


def test_demos_layout_resume_and_replay(tmp_path: Path) -> None:
    path = record_task_demos(TASK, 1, tmp_path, size=64)
    assert path == tmp_path / "libero_spatial" / "on_stove.hdf5"
    with h5py.File(path) as f:
        d = f["data/demo_0"]
        t = d.attrs["num_samples"]
        assert d["actions"].shape == (t, 7) and d["states"].shape[0] == t and d["rewards"][-1] == 1.0
        assert d["obs/agentview_rgb"].shape == (t, 64, 64, 3) and d["obs/agentview_rgb"].dtype == np.uint8
        assert d["obs/eye_in_hand_depth"].shape == (t, 64, 64, 1)
        assert d["cameras/agentview/intrinsics"].shape == (3, 3)
        wrist = d["cameras/robot0_eye_in_hand/extrinsics"][()]
        assert wrist.shape == (t, 4, 4) and not np.allclose(wrist[0], wrist[-1])  # the wrist camera moves
        assert f["data"].attrs["instruction"] == TASK.instruction
        first_actions = d["actions"][()]
        init = d.attrs["init_state_hash"]
    assert init not in {state_hash(s) for s in load_task_states(TASK)}  # never an evaluation scene
    record_task_demos(TASK, 2, tmp_path, size=64)  # resumes: one more demo, the first untouched
    with h5py.File(path) as f:
        assert sorted(f["data"]) == ["demo_0", "demo_1"]
        np.testing.assert_array_equal(f["data/demo_0/actions"][()], first_actions)
        assert f["data/demo_1"].attrs["seed"] != f["data/demo_0"].attrs["seed"]
        state0 = f["data/demo_0/states"][0]
    env = GdbenchEnv(TASK, cameras=())
    try:
        env.restore_trial({"state": state0})
        for a in first_actions:
            *_, info = env.advance(a)
        assert info["success"]  # the recorded actions replay to success from the recorded state
    finally:
        env.close()


def test_noisy_demos_store_the_experts_clean_labels_and_replay_from_what_ran(tmp_path: Path) -> None:
    """DART demos (--noise): the env ran noisy actions, the labels are the expert's own in each state."""
    path = record_task_demos(TASK, 1, tmp_path, size=64, noise=0.2)
    with h5py.File(path) as f:
        data = f["data"]
        assert data.attrs["action_noise"] == 0.2 and data.attrs["recorded_by"].startswith("gdbench ")
        d = data["demo_0"]
        labels, ran, init, state0 = d["actions"][()], d["executed_actions"][()], d["init_state"][()], d["states"][0]
    assert labels.shape == ran.shape
    arm = np.abs(labels[:, :6] - ran[:, :6])
    assert arm.mean() > 0.05  # the noise was executed ...
    np.testing.assert_array_equal(labels[:, 6], ran[:, 6])  # ... on the arm only, never the gripper
    env = GdbenchEnv(TASK, cameras=())
    try:  # the episode as it ran: the initial scene, the settle steps, the executed actions
        env.restore_trial({"state": init})
        for _ in range(TASK.settle_steps):
            env.advance(env.noop_action)
        np.testing.assert_array_equal(env.demo_frame((), 64)["states"], state0)
        for a in ran:
            *_, info = env.advance(a)
        assert info["success"]  # what ran reproduces the successful demo
    finally:
        env.close()
    with pytest.raises(GdbenchError, match="--noise 0.2"):
        record_task_demos(TASK, 2, tmp_path, size=64)  # one file, one noise level


def test_perturbed_demos_start_from_their_own_perturbed_scene_and_replay(tmp_path: Path) -> None:
    """--perturb object_shift=swap: the drawn scene's objects trade places before the expert starts;
    init_state is that perturbed scene, so it (and not the drawn one) replays the demo."""
    task = load_suite("libero_object").task("butter")
    path = record_task_demos(task, 1, tmp_path, size=64, perturb=["object_shift=swap"])
    with h5py.File(path) as f:
        data = f["data"]
        assert json.loads(data.attrs["perturbations"]) == ["object_shift=swap"]
        d = data["demo_0"]
        detail = json.loads(d.attrs["perturbation_detail"])["object_shift=swap"]
        init, state0, actions, seed = d["init_state"][()], d["states"][0], d["actions"][()], int(d.attrs["seed"])
    assert detail["changed"] and len(detail["swapped"]) == 2  # two objects traded places
    env = GdbenchEnv(task, cameras=())
    try:
        drawn = env.sample_state(np.random.default_rng(seed))
        assert not np.allclose(init, drawn)  # what was stored is not the scene as drawn ...
        assert detail["perturbed_state_hash"] == state_hash(init)  # ... but the scene the episode started from
        env.restore_trial({"state": init})
        for _ in range(task.settle_steps):
            env.advance(env.noop_action)
        np.testing.assert_array_equal(env.demo_frame((), 64)["states"], state0)
        for a in actions:
            *_, info = env.advance(a)
        assert info["success"]
    finally:
        env.close()
    with pytest.raises(GdbenchError, match="--perturb object_shift=swap"):
        record_task_demos(task, 2, tmp_path, size=64)  # one file, one set of perturbations
    with pytest.raises(SettingError, match="distractors=one"):
        record_task_demos(task, 1, tmp_path / "x", size=64, perturb=["distractors=one"])
    p = subprocess.run([sys.executable, "-m", "gdbench.cli", "demos", "--suite", "libero_object", "--task", "butter",
                        "--episodes", "1", "--out", str(tmp_path / "y"), "--perturb", "camera=small"],
                       capture_output=True, text=True, cwd=REPO_DIR, timeout=120, check=False)
    assert p.returncode == 2 and "object_shift, robot_init" in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "y").exists()  # refused before any env was built


def test_sidecars_command(tmp_path: Path) -> None:
    demos = record_task_demos(TASK, 1, tmp_path, size=64)
    assert pending_sidecars(demos) == 1
    p = subprocess.run([sys.executable, "-m", "gdbench.cli", "sidecars", str(tmp_path)], capture_output=True,
                       text=True, cwd=REPO_DIR, timeout=300, check=False)
    assert p.returncode == 0, p.stderr
    assert "1/1 [" in p.stderr  # the progress bar has a total (and so an ETA)
    assert pending_sidecars(demos) == 0
    out = tmp_path / "libero_spatial" / "on_stove.sidecars.hdf5"
    with h5py.File(out) as f, h5py.File(tmp_path / "libero_spatial" / "on_stove.hdf5") as demos:
        t = demos["data/demo_0"].attrs["num_samples"]
        g = f["demo_0/agentview"]
        assert g["flow"].shape == (t - 1, 64, 64, 2) and g["scene_flow"].shape == (t - 1, 64, 64, 3)
        mask = g["mask"][()]
        assert 0.5 < mask.mean() <= 1.0
        sf = g["scene_flow"][()].astype(np.float32)
        assert np.all(sf[~mask] == 0)
        # the agent view is static and most of the scene too: the typical scene flow is tiny,
        # but the arm moves, so some pixels move by centimetres
        assert np.median(np.abs(sf[mask])) < 1e-3
        assert np.percentile(np.linalg.norm(sf[mask], axis=-1), 99) > 2e-3
        assert g.attrs["camera"] == "agentview" and g.attrs["task"] == "on_stove"
    q = subprocess.run([sys.executable, "-m", "gdbench.cli", "sidecars", str(tmp_path / "nothing")],
                       capture_output=True, text=True, cwd=REPO_DIR, timeout=60, check=False)
    assert q.returncode == 2
