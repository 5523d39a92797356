"""Meta-World demos: the package's scripted policies recorded as LeRobot's Meta-World env shows a policy the
scene, exported with LeRobot's Meta-World features, and read back by LeRobot's own dataset class."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import av
import h5py
import numpy as np
import pytest

from gdbench.demos import lerobot as lr
from gdbench.demos.record import record_task_demos
from gdbench.errors import DataError, SettingError
from gdbench.families import family_of, load_suite
from gdbench.families.init_states import load_task_hashes
from gdbench.policies.conventions import get_convention
from gdbench.sim.scene import state_hash

SUITE, TASK, DEMOS, SIZE = "metaworld_mt10", "reach", 2, 64


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("mwdemos")
    return record_task_demos(load_suite(SUITE).task(TASK), DEMOS, out, size=SIZE)


@pytest.fixture(scope="module")
def dataset(recorded: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return lr.export_lerobot([recorded], tmp_path_factory.mktemp("mwds") / "ds")


def test_demo_file_holds_the_lerobot_view_and_replays(recorded: Path) -> None:
    task = load_suite(SUITE).task(TASK)
    frozen = {str(h) for h in load_task_hashes(task)}
    with h5py.File(recorded) as f:
        data = f["data"]
        assert data.attrs["layout"] == "metaworld" and data.attrs["family"] == "metaworld"
        env_args = json.loads(data.attrs["env_args"])["env_kwargs"]
        assert env_args["control_freq"] == 80 and env_args["cameras"] == ["corner2_lerobot"]
        demo = data["demo_0"]
        t = int(demo.attrs["num_samples"])
        actions, init = demo["actions"][()], demo["init_state"][()]
        obs = demo["obs"]
        assert actions.shape == (t, 4) and obs["state"].shape == (t, 39)
        assert obs["corner2_lerobot_rgb"].shape == (t, SIZE, SIZE, 3)
        assert demo["rewards"][-1] == 1.0 and demo["rewards"][:-1].sum() == 0
        first, state0 = obs["corner2_lerobot_rgb"][0], obs["state"][0]
        assert state_hash(init) not in frozen  # never an evaluation scene
        assert demo.attrs["init_state_hash"] == state_hash(init)
    # the init state and the actions replay the demo: same first view and state, success at its last step
    env = family_of(task).build_env(task, init_states=init[None], cameras=("corner2_lerobot",), image_size=SIZE)
    try:
        env.restore_trial({"trial": 0})
        o = env.observe()
        np.testing.assert_array_equal(o["corner2_lerobot_image"], first)
        np.testing.assert_array_equal(o["state"], state0)
        success = [env.advance(a)[1] for a in actions]
        assert success[-1] and not any(success[:-1])
    finally:
        env.close()


def test_export_has_lerobot_metaworld_features(recorded: Path, dataset: Path) -> None:
    info = json.loads((dataset / "meta/info.json").read_text())
    assert info["robot_type"] == "sawyer" and info["fps"] == 80
    feats = info["features"]
    assert feats["observation.image"]["shape"] == [SIZE, SIZE, 3] and feats["observation.image"]["dtype"] == "video"
    assert feats["observation.state"]["shape"] == [4] and feats["action"]["shape"] == [4]
    assert "observation.images.image" not in feats
    assert json.loads((dataset / "meta/gdbench.json").read_text())["layout"] == "metaworld"
    # every frame as the lerobot_metaworld convention hands it to a policy (mirrored), not the raw render
    convention = get_convention("lerobot_metaworld")
    with h5py.File(recorded) as f:
        demos = [f["data"][f"demo_{i}"] for i in range(DEMOS)]
        raw = np.concatenate([d["obs"]["corner2_lerobot_rgb"][()] for d in demos]).astype(np.int16)
        states = np.concatenate([d["obs"]["state"][()] for d in demos])
        enc = np.stack([convention.encode({"corner2_lerobot_image": r.astype(np.uint8), "state": s,
                                           "instruction": "x"})["observation.image"] for r, s in zip(raw, states)])
    with av.open(str(dataset / "videos/observation.image/chunk-000/file-000.mp4")) as c:
        frames = np.stack([fr.to_ndarray(format="rgb24") for fr in c.decode(c.streams.video[0])]).astype(np.int16)
    assert frames.shape == raw.shape
    err = np.abs(frames - enc).mean()
    assert err < 8.0, err  # lossy H.264 on yuv420p at 64 px: a few levels on average
    assert np.abs(frames - raw).mean() > 3 * err, (np.abs(frames - raw).mean(), err)
    import pyarrow.parquet as pq

    table = pq.read_table(dataset / "data/chunk-000/file-000.parquet").to_pydict()
    np.testing.assert_allclose(np.array(table["observation.state"]), states[:, :4].astype(np.float32))


def test_one_dataset_holds_one_layout(recorded: Path, tmp_path: Path) -> None:
    libero = record_task_demos(load_suite("libero_spatial").task("on_stove"), 1, tmp_path / "lib", size=SIZE)
    with pytest.raises(DataError, match="layout"):
        lr.export_lerobot([recorded, libero], tmp_path / "mixed")
    assert not (tmp_path / "mixed").exists()


def test_metaworld_demos_refuse_execution_noise(tmp_path: Path) -> None:
    with pytest.raises(SettingError, match="noise"):
        record_task_demos(load_suite(SUITE).task(TASK), 1, tmp_path, size=SIZE, noise=0.1)


@pytest.mark.slow
def test_lerobot_reads_the_export(recorded: Path, dataset: Path) -> None:
    """LeRobot's own LeRobotDataset (its interpreter) loads the export: features, lengths and frame 0."""
    from gdbench.policies.lerobot import child_env, lerobot_python

    python = lerobot_python()  # made by make setup, as for every LeRobot test
    code = ("import json, sys\nfrom lerobot.datasets.lerobot_dataset import LeRobotDataset\n"
            "ds = LeRobotDataset('gdbench/mw', root=sys.argv[1], video_backend='pyav')\n"
            "x = ds[0]\n"
            "print(json.dumps({'n': len(ds), 'episodes': ds.num_episodes, 'image': list(x['observation.image'].shape),"
            " 'state': x['observation.state'].tolist(), 'action': x['action'].tolist(), 'task': x['task']}))\n")
    out = subprocess.run([str(python), "-c", code, str(dataset)], capture_output=True, text=True, env=child_env(),
                         timeout=600, check=False)
    assert out.returncode == 0, out.stderr[-3000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    with h5py.File(recorded) as f:
        d0 = f["data"]["demo_0"]
        total = sum(int(f["data"][f"demo_{i}"].attrs["num_samples"]) for i in range(DEMOS))
        assert got["n"] == total and got["episodes"] == DEMOS and got["image"] == [3, SIZE, SIZE]
        np.testing.assert_allclose(got["state"], d0["obs"]["state"][0, :4], rtol=1e-6)
        np.testing.assert_allclose(got["action"], d0["actions"][0], rtol=1e-6)
        assert got["task"] == f["data"].attrs["instruction"]
