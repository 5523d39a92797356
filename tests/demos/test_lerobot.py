"""LeRobot v3.0 export of real demos (`gdbench demos --format lerobot`, `gdbench export-lerobot`), read
back with pyarrow and PyAV and checked field by field against the HDF5 episodes; the usage errors;
a failed export leaving nothing behind. One recording (two demos of one task, 64 px) serves all; the
task table of several tasks is checked on synthetic episodes."""

from __future__ import annotations

import json
from pathlib import Path

import av
import h5py
import numpy as np
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from gdbench.cli import cli
from gdbench.demos import lerobot as lr
from gdbench.demos.record import record_task_demos
from gdbench.errors import DataError, GdbenchError
from gdbench.families import load_suite

SUITE = "libero_spatial"
TASK = "on_stove"
DEMOS = 2
SIZE = 64
VIDEO_KEYS = ("observation.images.image", "observation.images.image2")


def invoke(*args: str):
    return CliRunner(mix_stderr=False).invoke(cli, list(args))


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("demos")
    record_task_demos(load_suite(SUITE).task(TASK), DEMOS, out, size=SIZE)
    return out


@pytest.fixture(scope="module")
def dataset(recorded: Path) -> Path:
    """`gdbench demos --format lerobot` over the recorded files (already complete: it only exports)."""
    args = ["demos", "--suite", SUITE, "--task", TASK, "--episodes", str(DEMOS), "--image-size", str(SIZE),
            "--out", str(recorded), "--format", "lerobot"]
    p = invoke(*args)
    assert p.exit_code == 0, p.output + p.stderr
    root = recorded / "lerobot" / SUITE
    assert str(root) in p.stdout
    again = invoke(*args)  # a second export never replaces the first
    assert again.exit_code == 2 and "already exists" in again.stderr, again.stderr
    return root


@pytest.fixture(scope="module")
def episodes(recorded: Path) -> list[dict]:
    """The HDF5 episodes in export order (demo by demo)."""
    out = []
    f = recorded / SUITE / f"{TASK}.hdf5"
    with h5py.File(f) as h:
        data = h["data"]
        assert data.attrs["image_orientation"] == "raw"
        for name in (f"demo_{i}" for i in range(DEMOS)):
            d = data[name]
            t = int(d.attrs["num_samples"])
            obs = d["obs"]
            out.append({"task": str(d.attrs["instruction"]), "actions": d["actions"][()], "t": t, "demo": name,
                        "file": f.name, "state": np.concatenate([obs["ee_pos"][()], obs["ee_ori"][()],
                                                                 obs["gripper_states"][()]], axis=1),
                        "observation.images.image": obs["agentview_rgb"][()],
                        "observation.images.image2": obs["eye_in_hand_rgb"][()]})
    return out


def test_info_json(dataset: Path, episodes: list[dict]) -> None:
    info = json.loads((dataset / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["robot_type"] == "panda" and info["fps"] == 20
    assert info["total_episodes"] == len(episodes) == 2
    assert info["total_frames"] == sum(e["t"] for e in episodes)
    assert info["total_tasks"] == 1 and info["splits"] == {"train": "0:2"}
    assert info["chunks_size"] == 1000 and info["data_files_size_in_mb"] == 100
    assert info["video_files_size_in_mb"] == 200
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert info["video_path"] == "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    f = info["features"]
    assert set(f) == {*VIDEO_KEYS, "observation.state", "action", "timestamp", "frame_index", "episode_index",
                      "index", "task_index"}
    for key in VIDEO_KEYS:
        assert f[key]["dtype"] == "video" and f[key]["shape"] == [SIZE, SIZE, 3]
        assert f[key]["names"] == ["height", "width", "channels"]
        assert f[key]["info"] == {"video.height": SIZE, "video.width": SIZE, "video.codec": "h264",
                                  "video.pix_fmt": "yuv420p", "video.is_depth_map": False, "video.fps": 20,
                                  "video.channels": 3, "has_audio": False}
    assert f["observation.state"]["dtype"] == "float32" and f["observation.state"]["shape"] == [8]
    assert len(f["observation.state"]["names"]) == 8
    assert f["action"]["dtype"] == "float32" and f["action"]["shape"] == [7] and len(f["action"]["names"]) == 7
    assert f["timestamp"] == {"dtype": "float32", "shape": [1], "names": None}
    assert all(f[k] == {"dtype": "int64", "shape": [1], "names": None}
               for k in ("frame_index", "episode_index", "index", "task_index"))


def test_tasks_and_episodes_tables(dataset: Path, episodes: list[dict]) -> None:
    tasks = pq.read_table(dataset / "meta/tasks.parquet")
    assert tasks.column("__index_level_0__").to_pylist() == [episodes[0]["task"]]
    assert tasks.column("task_index").to_pylist() == [0]
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["__index_level_0__"]
    eps = pq.read_table(dataset / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    start = 0
    for i, (row, e) in enumerate(zip(eps, episodes, strict=True)):
        assert row["episode_index"] == i and row["tasks"] == [e["task"]] and row["length"] == e["t"]
        assert (row["dataset_from_index"], row["dataset_to_index"]) == (start, start + e["t"])
        assert (row["data/chunk_index"], row["data/file_index"]) == (0, 0)
        assert (row["meta/episodes/chunk_index"], row["meta/episodes/file_index"]) == (0, 0)
        for key in VIDEO_KEYS:
            assert (row[f"videos/{key}/chunk_index"], row[f"videos/{key}/file_index"]) == (0, 0)
            assert row[f"videos/{key}/from_timestamp"] == pytest.approx(start / 20)
            assert row[f"videos/{key}/to_timestamp"] == pytest.approx((start + e["t"]) / 20)
            assert np.shape(row[f"stats/{key}/mean"]) == (3, 1, 1)
        np.testing.assert_allclose(row["stats/action/mean"], e["actions"].astype(np.float32).mean(0), rtol=1e-5,
                                   atol=1e-7)
        assert row["stats/action/count"] == [e["t"]] and row["stats/observation.state/q50"]
        start += e["t"]
    prov = json.loads((dataset / "meta/gdbench.json").read_text())
    assert prov["orientation"] == "rot180" and prov["suites"] == [SUITE]
    assert [(p["file"], p["demo"]) for p in prov["episodes"]] == [(e["file"], e["demo"]) for e in episodes]


def test_frames_table_matches_the_demos(dataset: Path, episodes: list[dict]) -> None:
    files = sorted((dataset / "data").rglob("*.parquet"))
    assert files == [dataset / "data/chunk-000/file-000.parquet"]
    table = pq.read_table(files[0])
    assert table.column_names == ["action", "observation.state", "timestamp", "frame_index", "episode_index",
                                  "index", "task_index"]
    col = {k: table.column(k).to_numpy() if k not in ("action", "observation.state")
           else np.stack(table.column(k).to_numpy(zero_copy_only=False)) for k in table.column_names}
    total = sum(e["t"] for e in episodes)
    np.testing.assert_array_equal(col["index"], np.arange(total))  # continuous over the dataset
    at = 0
    for i, e in enumerate(episodes):
        rows = slice(at, at + e["t"])
        np.testing.assert_array_equal(col["action"][rows], e["actions"].astype(np.float32))  # exact
        np.testing.assert_array_equal(col["observation.state"][rows], e["state"].astype(np.float32))
        np.testing.assert_array_equal(col["frame_index"][rows], np.arange(e["t"]))
        np.testing.assert_array_equal(col["episode_index"][rows], i)
        np.testing.assert_array_equal(col["task_index"][rows], 0)
        np.testing.assert_array_equal(col["timestamp"][rows], (np.arange(e["t"]) / 20).astype(np.float32))
        at += e["t"]
    assert col["action"].dtype == np.float32 and col["observation.state"].dtype == np.float32
    stats = json.loads((dataset / "meta/stats.json").read_text())
    actions = np.concatenate([e["actions"] for e in episodes]).astype(np.float32)
    np.testing.assert_allclose(stats["action"]["mean"], actions.mean(0), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(stats["action"]["max"], actions.max(0))
    assert stats["index"]["count"] == [total] and np.shape(stats["observation.images.image2"]["std"]) == (3, 1, 1)
    assert {"min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"} == set(stats["action"])


@pytest.mark.parametrize("key", VIDEO_KEYS)
def test_videos_match_the_demos_rotated(dataset: Path, episodes: list[dict], key: str) -> None:
    with av.open(str(dataset / f"videos/{key}/chunk-000/file-000.mp4")) as c:
        s = c.streams.video[0]
        assert s.codec_context.name == "h264" and (s.width, s.height) == (SIZE, SIZE)
        decoded = [(float(f.pts * f.time_base), f.to_ndarray(format="rgb24")) for f in c.decode(s)]
    total = sum(e["t"] for e in episodes)
    assert len(decoded) == total
    np.testing.assert_allclose([t for t, _ in decoded], np.arange(total) / 20, atol=1e-6)
    frames = np.stack([f for _, f in decoded]).astype(np.int16)
    at = 0
    for e in episodes:
        raw = e[key].astype(np.int16)
        got = frames[at:at + e["t"]]
        err = np.abs(got - raw[:, ::-1, ::-1]).mean()  # stored as the policy sees them: rotated 180 degrees
        assert err < 4.0, err  # lossy H.264 on yuv420p: a few levels on average
        assert np.abs(got - raw).mean() > 3 * err  # and not the raw render
        at += e["t"]


def test_export_command_and_its_usage_errors(recorded: Path, dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "again"
    one = recorded / SUITE / f"{TASK}.hdf5"
    p = invoke("export-lerobot", str(recorded), "--out", str(out))  # a folder: its demo files
    assert p.exit_code == 0, p.output + p.stderr
    info = json.loads((out / "meta/info.json").read_text())
    assert info["total_episodes"] == DEMOS and info["total_tasks"] == 1
    assert (out / "videos/observation.images.image/chunk-000/file-000.mp4").stat().st_size > 0
    exists = invoke("export-lerobot", str(one), "--out", str(out))
    assert exists.exit_code == 2 and "already exists" in exists.stderr and "never overwritten" in exists.stderr
    codec = invoke("export-lerobot", str(one), "--out", str(tmp_path / "x"), "--codec", "vp9")
    assert codec.exit_code == 2 and "'h264'" in codec.stderr and "'av1'" in codec.stderr
    fmt = invoke("demos", "--suite", SUITE, "--out", str(tmp_path), "--format", "parquet")
    assert fmt.exit_code == 2 and "'hdf5'" in fmt.stderr and "'lerobot'" in fmt.stderr
    junk = tmp_path / "junk.hdf5"
    junk.write_text("not hdf5")
    bad = invoke("export-lerobot", str(junk), "--out", str(tmp_path / "y"))
    assert bad.exit_code == 2 and "junk.hdf5 is not a readable HDF5 file" in bad.stderr, bad.stderr
    empty = invoke("export-lerobot", str(tmp_path / "again"), "--out", str(tmp_path / "z"))
    assert empty.exit_code == 2 and "no demo files" in empty.stderr, empty.stderr
    assert not any((tmp_path / n).exists() for n in ("x", "y", "z", "y.partial"))
    small = invoke("export-lerobot", str(one), "--out", str(tmp_path / "small"), "--image-size", "16")
    assert small.exit_code == 0, small.output + small.stderr
    shapes = [f["shape"] for k, f in json.loads((tmp_path / "small/meta/info.json").read_text())["features"].items()
              if k.startswith("observation.images.")]
    assert shapes and all(16 in s and 3 in s and len(s) == 3 and s.count(16) == 2 for s in shapes)
    size = json.loads((tmp_path / "small/meta/gdbench.json").read_text())["resized_from"]
    assert size > 16  # recorded, for the lerobot card to resize alike
    up = invoke("export-lerobot", str(one), "--out", str(tmp_path / "up"), "--image-size", str(size * 2))
    assert up.exit_code == 2 and "resized down, never up" in up.stderr, up.stderr
    assert not (tmp_path / "up").exists() and not (tmp_path / "up.partial").exists()


def synthetic(t: int = 5, size: int = 16, task: str = "stack the blocks", **kw) -> lr.Episode:
    rng = np.random.default_rng(t)
    images = {cam: rng.integers(0, 256, (t, size, size, 3), dtype=np.uint8) for cam in lr.CAMERA_KEYS}
    return lr.Episode(task=task, actions=rng.normal(size=(t, 7)), state=rng.normal(size=(t, 8)), images=images, **kw)


def test_a_failed_export_leaves_nothing_and_bad_episodes_are_named(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    with (pytest.raises(DataError, match=r"frames of \(32, 32\) px in a dataset of \(16, 16\) px"),
          lr.LeRobotWriter(root, 20, (16, 16)) as w):
        w.add(synthetic())
        w.add(synthetic(size=32))
    assert not root.exists() and not (tmp_path / "ds.partial").exists()
    with pytest.raises(DataError, match=r"episode state has shape \(5, 6\), expected \(5, 8\)"):
        lr.Episode(task="t", actions=np.zeros((5, 7)), state=np.zeros((5, 6)), images=synthetic().images)
    with pytest.raises(DataError, match="valid: raw, rot180"):
        synthetic(orientation="flipped")
    with pytest.raises(DataError, match="non-empty instruction"):
        synthetic(task=" ")
    with pytest.raises(GdbenchError, match="unknown video codec 'vp9'; valid: h264, av1"):
        lr.LeRobotWriter(root, 20, (16, 16), codec="vp9")
    # a rot180 episode is stored as it is; a raw one rotated
    ep = synthetic(orientation="rot180")
    np.testing.assert_array_equal(ep.frames("agentview"), ep.images["agentview"])
    raw = synthetic()
    np.testing.assert_array_equal(raw.frames("agentview"), raw.images["agentview"][:, ::-1, ::-1])
    assert lr._demo_names({"demo_10": 0, "demo_9": 0, "demo_x": 0, "mask": 0}) == ["demo_9", "demo_10"]


def test_tasks_are_numbered_by_first_appearance(tmp_path: Path) -> None:
    with lr.LeRobotWriter(tmp_path / "ds", 10, (16, 16)) as w:
        for t, task in ((3, "open the drawer"), (4, "close the drawer"), (5, "open the drawer")):
            w.add(synthetic(t, task=task))
    tasks = pq.read_table(tmp_path / "ds/meta/tasks.parquet")
    assert tasks.column("__index_level_0__").to_pylist() == ["open the drawer", "close the drawer"]
    frames = pq.read_table(tmp_path / "ds/data/chunk-000/file-000.parquet")
    assert frames.column("task_index").to_pylist() == [0] * 3 + [1] * 4 + [0] * 5
    assert frames.column("timestamp").to_pylist()[3:5] == pytest.approx([0.0, 0.1])  # fps 10, each from 0
    info = json.loads((tmp_path / "ds/meta/info.json").read_text())
    assert info["total_tasks"] == 2 and info["total_frames"] == 12 and info["fps"] == 10
