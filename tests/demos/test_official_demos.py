"""`gdbench demos` on the official LIBERO (the benchmark's own interpreter, a real episode): new
scenes from the benchmark's own placement, images as openpi's client sees them with depth and
camera poses that agree with the scene, the demo replaying to success, and the sidecars and the
native model's loader reading it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from gdbench.families import open_task
from gdbench.families.init_states import load_task_hashes
from gdbench.geometry import backproject
from gdbench.models.gaussiandream.data import DemoData
from gdbench.official.client import OfficialLiberoEnv
from gdbench.paths import REPO_DIR

SUITE = "official_libero_object"
TASK = "pick_up_the_alphabet_soup_and_place_it_in_the_basket"


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gdbench.cli", *args], capture_output=True, text=True,
                          cwd=REPO_DIR, timeout=900, check=False)


def replayed(task: Any, hashes: Any, init: np.ndarray, actions: np.ndarray) -> tuple[str, bool]:
    """A demo's init state and actions replayed in a fresh env: the restored state's hash, and success."""
    env = OfficialLiberoEnv(task, init_states=hashes, cameras=(), always_render=False)
    try:
        env.init_states = init[None]
        restored = env.restore_trial({"trial": 0})["init_state_hash"]
        for _ in range(task.settle_steps):
            env.advance(env.noop_action)
        for a in actions:
            *_, info = env.advance(a)
        return restored, bool(info["success"])
    finally:
        env.close()


def test_official_demos_record_replay_and_load(tmp_path: Path) -> None:
    r = cli("demos", "--suite", SUITE, "--task", TASK, "--episodes", "1", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr[-3000:]
    path = tmp_path / SUITE / f"{TASK}.hdf5"
    task, hashes = open_task(SUITE, TASK)
    with h5py.File(path) as f:
        data, d = f["data"], f["data/demo_0"]
        assert data.attrs["family"] == "official_libero" and data.attrs["image_orientation"] == "rot180"
        t = int(d.attrs["num_samples"])
        assert d["obs/agentview_rgb"].shape == (t, 256, 256, 3)  # the official render size by default
        assert d["states"].shape == (t, len(d["init_state"])) and d["obs/ee_ori"].shape == (t, 3)
        init_hash = d.attrs["init_state_hash"]
        assert init_hash not in set(load_task_hashes(task))  # never an evaluation scene
        init, actions, rgb = d["init_state"][()], d["actions"][()], d["obs/agentview_rgb"][()]
        depth = d["obs/agentview_depth"][0, :, :, 0]
        K, pose = d["cameras/agentview/intrinsics"][()], d["cameras/agentview/extrinsics"][0]
        wrist = d["cameras/robot0_eye_in_hand/extrinsics"][()]
    assert not np.allclose(wrist[0], wrist[-1])  # the wrist camera moves with the hand
    # the depth (metres), intrinsics and pose describe the scene: the floor under the bottom image rows
    # lies at z = 0 (a wrong orientation, a non-metric depth or a wrong pose would not give that)
    upright = depth[:, ::-1]  # rot180 -> upright: flip the columns
    v, u = np.mgrid[230:256, 0:256:16].astype(np.float64)
    cam = backproject(upright[230:256, 0:256:16], K, u, v)
    world = cam @ pose[:3, :3].T + pose[:3, 3]
    np.testing.assert_allclose(world[..., 2], 0.0, atol=0.01)

    # the demo's init state and actions replay to success in a fresh env
    assert replayed(task, hashes, init, actions) == (init_hash, True)

    # the sidecars and the native model's loader read it, in robosuite's raw orientation
    r = cli("sidecars", str(tmp_path))
    assert r.returncode == 0, r.stderr[-3000:]
    loaded = DemoData(tmp_path, image_size=256, map_size=16, render_size=32, with_targets=True)
    assert len(loaded.demos) == 1 and len(loaded.demos[0]) == t
    np.testing.assert_array_equal(loaded.demos[0].agent, rgb[:, ::-1, ::-1])


def test_layout_randomised_official_demos_start_from_their_shifted_scene(tmp_path: Path) -> None:
    import json

    from gdbench.official import wire

    r = cli("demos", "--suite", SUITE, "--task", TASK, "--episodes", "1", "--out", str(tmp_path),
            "--perturb", "object_shift=swap")
    assert r.returncode == 0, r.stderr[-3000:]
    task, hashes = open_task(SUITE, TASK)
    with h5py.File(tmp_path / SUITE / f"{TASK}.hdf5") as f:
        assert json.loads(f["data"].attrs["perturbations"]) == ["object_shift=swap"]
        d = f["data/demo_0"]
        detail = json.loads(d.attrs["perturbation_detail"])["object_shift=swap"]
        init, actions = d["init_state"][()], d["actions"][()]
        first = d["states"][0]
        sampled = d.attrs["init_state_hash"]
    assert len(detail["swapped"]) == 2 and detail["changed"]
    assert sampled not in set(load_task_hashes(task))  # the scene before the swap: never an evaluation one
    assert wire.state_digest(init) == detail["perturbed_state_hash"]  # the demo starts where the swap put it
    assert not np.array_equal(init, first)  # (the first frame is after the settle steps)
    assert replayed(task, hashes, init, actions)[1]  # and replays to success from there
