"""Demonstrations as a LeRobot dataset (codebase v3.0), the layout most VLA fine-tuning code reads.

Written from episodes in memory (:class:`LeRobotWriter`) or from ``gdbench demos`` HDF5 files
(:func:`export_lerobot`, ``gdbench export-lerobot`` and ``gdbench demos --format lerobot``)::

    <root>/meta/info.json                       codebase_version "v3.0", fps, totals, paths, features
    <root>/meta/tasks.parquet                   one row a task: task_index, the instruction as the index
    <root>/meta/episodes/chunk-000/file-000.parquet   one row an episode: tasks, length, where its rows
                                                and video frames are, its stats/<feature>/<stat>
    <root>/meta/stats.json                      the dataset's stats (normalisation)
    <root>/meta/gdbench.json                    provenance: each episode's source file, demo and seed
    <root>/data/chunk-000/file-000.parquet      one row a frame: action, observation.state, timestamp,
                                                frame_index, episode_index, index, task_index
    <root>/videos/<key>/chunk-000/file-000.mp4  one stream a camera, the episodes back to back

Features follow LeRobot's own LIBERO datasets (HuggingFaceVLA/libero) and its LIBERO env:
``observation.images.image`` (the agent view), ``observation.images.image2`` (the wrist view),
``observation.state`` (8 float32: eef position, eef axis-angle, the two gripper fingers) and
``action`` (7 float32, OSC_POSE deltas and the gripper); the task is the instruction. Frame ``t``
pairs the observation before action ``t`` with that action, as the HDF5 demos do.

Meta-World demos (``layout = "metaworld"``) follow LeRobot's Meta-World env instead: ``observation.image`` (corner2
where that env puts it, mirrored as it returns it), ``observation.state`` (4 float32: hand xyz, gripper),
``action`` (4 float32: dx dy dz, gripper), robot ``sawyer``, 80 frames a second (the package's control rate).
One dataset holds one layout.

LIBERO images are stored **rotated 180 degrees** from robosuite's raw render, as LeRobot's LIBERO data and
openpi's client hold them (what a LIBERO policy sees): a file's ``image_orientation`` is undone
with :func:`gdbench.geometry.raw_view` and the raw view rotated. Videos are H.264 (libx264, yuv420p,
a keyframe every 2 frames as LeRobot encodes them, so a random frame decodes fast): LeRobot's own
default, AV1 (libsvtav1), decodes only where the FFmpeg build has an AV1 decoder, while H.264 plays
in every FFmpeg, browser and torchcodec build; ``codec="av1"`` writes AV1 instead. The dataset is
built in ``<root>.partial`` and renamed when complete, and an existing dataset is never replaced.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any, Self

import numpy as np

from gdbench.errors import DataError, GdbenchError

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000  # files per chunk folder
DATA_FILES_SIZE_IN_MB = 100  # a data file is closed past this (LeRobot's defaults)
VIDEO_FILES_SIZE_IN_MB = 200
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
TASKS_PATH = "meta/tasks.parquet"
ORIENTATION = "rot180"  # how the dataset's frames are stored (gdbench.geometry.DEMO_ORIENTATIONS)
CAMERA_KEYS = {"agentview": "observation.images.image", "eye_in_hand": "observation.images.image2"}
STATE_KEY, ACTION_KEY = "observation.state", "action"
STATE_NAMES = ("eef_pos_x", "eef_pos_y", "eef_pos_z", "eef_axis_angle_x", "eef_axis_angle_y", "eef_axis_angle_z",
               "gripper_qpos_left", "gripper_qpos_right")
ACTION_NAMES = ("delta_x", "delta_y", "delta_z", "delta_axis_angle_x", "delta_axis_angle_y", "delta_axis_angle_z",
                "gripper")
INDEX_KEYS = ("timestamp", "frame_index", "episode_index", "index", "task_index")


@dataclass(frozen=True)
class Layout:
    """What a dataset of one kind holds: its cameras (an episode's camera -> feature key), state and action
    names, robot, and how its frames are stored from the raw render (a convention's orientation)."""

    name: str
    cameras: dict[str, str]
    state_names: tuple[str, ...]
    action_names: tuple[str, ...]
    robot_type: str
    orientation: str


LAYOUTS = {
    "libero": Layout("libero", CAMERA_KEYS, STATE_NAMES, ACTION_NAMES, "panda", ORIENTATION),
    # as lerobot.envs.metaworld hands them to a policy (gdbench's lerobot_metaworld convention)
    "metaworld": Layout("metaworld", {"corner2_lerobot": "observation.image"},
                        ("hand_x", "hand_y", "hand_z", "gripper"), ("delta_x", "delta_y", "delta_z", "gripper"),
                        "sawyer", "fliplr"),
}


def get_layout(name: str) -> Layout:
    if name not in LAYOUTS:
        raise DataError(f"unknown dataset layout {name!r}; valid: {', '.join(LAYOUTS)}")
    return LAYOUTS[name]


CODECS = {"h264": "libx264", "av1": "libsvtav1"}  # --codec -> PyAV encoder
GOP = 2  # a keyframe every 2 frames, as LeRobot encodes
CRF = {"h264": 23, "av1": 30}
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
IMAGE_STAT_FRAMES = 100  # frames sampled per episode for the image stats
INSTALL_HINT = "pip install 'gdbench[record]' (or pip install av pyarrow)"


@dataclass(frozen=True)
class Episode:
    """One demonstration in memory: ``T`` frames of the layout's cameras (``images[camera]``, ``(T, H, W, 3)``
    uint8 in ``orientation``; LIBERO: the two cameras of :data:`CAMERA_KEYS`), the policy state (LIBERO
    ``(T, 8)``), the executed actions (LIBERO ``(T, 7)``) and the instruction. ``source`` is kept as provenance."""

    task: str
    actions: np.ndarray
    state: np.ndarray
    images: dict[str, np.ndarray]
    orientation: str = "raw"
    source: dict[str, Any] = field(default_factory=dict)
    layout: str = "libero"

    def __post_init__(self) -> None:
        from gdbench.geometry import DEMO_ORIENTATIONS

        t = len(self.actions)
        where = f" ({self.source['file']}:{self.source.get('demo', '')})" if "file" in self.source else ""
        if t == 0:
            raise DataError(f"an episode needs at least one frame{where}")
        if not isinstance(self.task, str) or not self.task.strip():
            raise DataError(f"an episode's task must be a non-empty instruction, got {self.task!r}{where}")
        if self.orientation not in DEMO_ORIENTATIONS:
            raise DataError(f"image orientation {self.orientation!r}{where}; valid: {', '.join(DEMO_ORIENTATIONS)}")
        layout = get_layout(self.layout)
        expected = {"actions": (t, len(layout.action_names)), "state": (t, len(layout.state_names))}
        for name, shape in expected.items():
            got = np.shape(getattr(self, name))
            if got != shape:
                raise DataError(f"episode {name} has shape {got}, expected {shape}{where}")
        if set(self.images) != set(layout.cameras):
            raise DataError(f"episode cameras {sorted(self.images)}, expected {sorted(layout.cameras)}{where}")
        for cam, img in self.images.items():
            if img.dtype != np.uint8 or img.ndim != 4 or img.shape[0] != t or img.shape[-1] != 3:
                raise DataError(f"camera {cam}: frames of shape {img.shape} and dtype {img.dtype}, expected "
                                f"({t}, H, W, 3) uint8{where}")

    def frames(self, camera: str) -> np.ndarray:
        """The camera's frames as the dataset stores them (LIBERO: rotated 180 degrees from the raw render)."""
        from gdbench.geometry import raw_view
        from gdbench.policies.conventions import orient

        return orient(raw_view(self.images[camera], self.orientation), get_layout(self.layout).orientation)


def check_export_deps(codec: str = "h264") -> None:
    """Fail before any work, with the fix, when PyAV (with the codec's encoder) or pyarrow is missing."""
    if codec not in CODECS:
        raise GdbenchError(f"unknown video codec {codec!r}; valid: {', '.join(CODECS)}")
    try:
        import av
        import pyarrow  # noqa: F401
    except ImportError as e:
        raise GdbenchError(f"LeRobot export needs PyAV and pyarrow: {INSTALL_HINT} ({e})") from None
    try:
        av.codec.Codec(CODECS[codec], "w")
    except Exception as e:  # noqa: BLE001 - any failure here means no such encoder; say which
        raise GdbenchError(f"this PyAV {av.__version__} has no {CODECS[codec]} encoder for --codec {codec} "
                           f"({type(e).__name__}: {e}); valid here: "
                           f"{', '.join(k for k, v in CODECS.items() if v in av.codec.codecs_available)}") from None


def check_new_dataset(root: Path) -> None:
    """Refuse a dataset folder that already exists (a dataset is never replaced silently)."""
    if Path(root).exists():
        raise GdbenchError(f"{root} already exists; a LeRobot dataset is never overwritten: remove it or "
                           f"choose another folder")


def _next_file(chunk: int, file: int) -> tuple[int, int]:
    return (chunk + 1, 0) if file + 1 >= CHUNKS_SIZE else (chunk, file + 1)


def feature_stats(values: np.ndarray, axes: int | tuple[int, ...] = 0) -> dict[str, np.ndarray]:
    """LeRobot's per-feature stats of ``values`` reduced over ``axes``: min, max, mean, std, count and
    the quantiles q01, q10, q50, q90, q99."""
    v = np.asarray(values, dtype=np.float64)
    out = {"min": v.min(axis=axes), "max": v.max(axis=axes), "mean": v.mean(axis=axes), "std": v.std(axis=axes),
           "count": np.array([v.shape[0]], dtype=np.int64)}
    for q, value in zip(QUANTILES, np.quantile(v, QUANTILES, axis=axes), strict=True):
        out[f"q{round(q * 100):02d}"] = value
    return out


def _image_stats(frames: np.ndarray) -> dict[str, np.ndarray]:
    """Per-channel stats of an episode's frames in [0, 1], shaped (3, 1, 1) as LeRobot's are, from up
    to :data:`IMAGE_STAT_FRAMES` evenly spaced frames; frames of 300 px or more are subsampled by
    ``size // 150`` in each axis first, as LeRobot's own stats downsample them (480 px Meta-World frames
    then cost a ninth)."""
    pick = np.unique(np.round(np.linspace(0, len(frames) - 1, min(len(frames), IMAGE_STAT_FRAMES))).astype(int))
    size = max(frames.shape[1:3])
    step = size // 150 if size >= 300 else 1
    s = feature_stats(frames[pick, ::step, ::step].astype(np.float64) / 255.0, axes=(0, 1, 2))
    return {k: v if k == "count" else v.reshape(3, 1, 1) for k, v in s.items()}


def _pooled(stats: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Episode stats pooled into the dataset's (count-weighted means and quantiles, pooled variance)."""
    counts = np.array([float(s["count"][0]) for s in stats])
    w = (counts / counts.sum()).reshape(-1, *([1] * np.ndim(stats[0]["mean"])))
    means = np.stack([s["mean"] for s in stats])
    mean = (w * means).sum(axis=0)
    var = (w * (np.stack([s["std"] for s in stats]) ** 2 + (means - mean) ** 2)).sum(axis=0)
    out = {"min": np.min([s["min"] for s in stats], axis=0), "max": np.max([s["max"] for s in stats], axis=0),
           "mean": mean, "std": np.sqrt(var), "count": np.array([int(counts.sum())], dtype=np.int64)}
    for k in (k for k in stats[0] if k.startswith("q")):
        out[k] = (w * np.stack([s[k] for s in stats])).sum(axis=0)
    return out


def _jsonable(stats: dict[str, dict[str, np.ndarray]]) -> dict[str, dict[str, Any]]:
    return {k: {s: np.asarray(v).tolist() for s, v in st.items()} for k, st in stats.items()}


class _VideoStream:
    """One camera's mp4 files: episodes appended frame by frame, a new file past the size limit."""

    def __init__(self, root: Path, key: str, fps: int, size: tuple[int, int], codec: str, crf: int | None) -> None:
        self.root, self.key, self.fps, self.size, self.codec, self.crf = root, key, fps, size, codec, crf
        self.chunk, self.file, self.frames = 0, 0, 0
        self.container: Any = None

    @property
    def path(self) -> Path:
        return self.root / VIDEO_PATH.format(video_key=self.key, chunk_index=self.chunk, file_index=self.file)

    def _open(self) -> None:
        import av

        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.container = av.open(str(self.path), "w")
        options = {"g": str(GOP)}
        if self.crf is not None:
            options["crf"] = str(self.crf)
        if self.codec == "av1":
            options["preset"] = "12"  # as LeRobot encodes AV1: its fastest preset
        stream = self.container.add_stream(CODECS[self.codec], rate=self.fps, options=options)
        stream.height, stream.width = self.size
        stream.pix_fmt = "yuv420p"
        stream.time_base = Fraction(1, self.fps)
        self.stream, self.frames = stream, 0

    def add(self, frames: np.ndarray) -> dict[str, Any]:
        """Append an episode's frames; where they landed (the episode row's ``videos/<key>/...``)."""
        import av

        if self.container is None:
            self._open()
        start = self.frames
        meta = {f"videos/{self.key}/chunk_index": self.chunk, f"videos/{self.key}/file_index": self.file,
                f"videos/{self.key}/from_timestamp": start / self.fps,
                f"videos/{self.key}/to_timestamp": (start + len(frames)) / self.fps}
        for img in frames:
            frame = av.VideoFrame.from_ndarray(img, format="rgb24")
            frame.pts = self.frames
            self.frames += 1
            self.container.mux(self.stream.encode(frame))
        # (the muxer creates the file with its first packet: the encoder may still hold a short episode)
        if self.path.exists() and self.path.stat().st_size >= VIDEO_FILES_SIZE_IN_MB * 1024 * 1024:
            self.close()
            self.chunk, self.file = _next_file(self.chunk, self.file)
        return meta

    def close(self) -> None:
        if self.container is not None:
            self.container.mux(self.stream.encode(None))
            self.container.close()
            self.container = None

    def info(self) -> dict[str, Any]:
        """The feature's ``info`` (LeRobot's ``video.*`` keys), read back from the first file."""
        import av

        first = self.root / VIDEO_PATH.format(video_key=self.key, chunk_index=0, file_index=0)
        with av.open(str(first)) as c:
            s = c.streams.video[0]
            return {"video.height": s.height, "video.width": s.width, "video.codec": s.codec_context.codec.canonical_name,
                    "video.pix_fmt": s.pix_fmt, "video.is_depth_map": False, "video.fps": self.fps,
                    "video.channels": 3, "has_audio": False}


class LeRobotWriter:
    """Build a LeRobot v3.0 dataset at ``root`` episode by episode (``add``), completed by ``close``
    (or leaving a ``with`` block); on an error the partial folder is removed and ``root`` never appears.

    ``image_size`` is the frames' (H, W); ``fps`` the control rate (gdbench's suites: 20 Hz)."""

    def __init__(self, root: Path, fps: int, image_size: tuple[int, int], robot_type: str | None = None,
                 codec: str = "h264", crf: int | None = None, provenance: dict[str, Any] | None = None,
                 layout: str = "libero", source_size: tuple[int, int] | None = None) -> None:
        check_export_deps(codec)
        check_new_dataset(root)
        if fps <= 0:
            raise GdbenchError(f"fps must be positive, got {fps}")
        if source_size and source_size[0] < image_size[0]:
            raise DataError(f"frames of {source_size[0]} px cannot be exported at {image_size[0]} px: frames are "
                            f"resized down, never up")
        self.root = Path(root)
        self.tmp = self.root.with_name(self.root.name + ".partial")
        if self.tmp.exists():
            shutil.rmtree(self.tmp)  # an export that was interrupted: never a dataset
        self.tmp.mkdir(parents=True)
        self.layout = get_layout(layout)
        self.fps, self.image_size, self.codec = int(fps), tuple(image_size), codec
        # the episodes' frame size when it differs: each frame resized (area average) to image_size, the
        # resize the lerobot card repeats at inference for a checkpoint trained on it
        self.source_size = tuple(source_size) if source_size else self.image_size
        self.robot_type = robot_type or self.layout.robot_type
        crf = CRF[codec] if crf is None else crf
        self.videos = {cam: _VideoStream(self.tmp, key, self.fps, self.image_size, codec, crf)
                       for cam, key in self.layout.cameras.items()}
        self.tasks: dict[str, int] = {}
        self.episodes: list[dict[str, Any]] = []
        self.columns: dict[str, list[np.ndarray]] = {k: [] for k in (ACTION_KEY, STATE_KEY, *INDEX_KEYS)}
        self.data_file = (0, 0)
        self.data_rows: list[tuple[int, int, int]] = []  # (chunk, file, rows) of each episode
        self.data_bytes = 0
        self.image_stats: dict[str, list[dict[str, np.ndarray]]] = {cam: [] for cam in self.layout.cameras}
        self.provenance = {"layout": self.layout.name, "orientation": self.layout.orientation,
                           "cameras": dict(self.layout.cameras), **(provenance or {}), "episodes": []}
        if self.source_size != self.image_size:
            self.provenance.update(resized_from=int(self.source_size[0]), resize="area")

    @property
    def total_frames(self) -> int:
        return sum(e["length"] for e in self.episodes)

    def add(self, ep: Episode) -> int:
        """Append one episode; its episode index."""
        index, start, t = len(self.episodes), self.total_frames, len(ep.actions)
        if ep.layout != self.layout.name:
            raise DataError(f"a {ep.layout} episode in a {self.layout.name} dataset; one dataset holds one layout")
        for cam in self.layout.cameras:
            if ep.images[cam].shape[1:3] != self.source_size:
                raise DataError(f"camera {cam}: frames of {ep.images[cam].shape[1:3]} px in a dataset of "
                                f"{self.source_size} px")
        task = self.tasks.setdefault(ep.task, len(self.tasks))
        cols = {ACTION_KEY: np.asarray(ep.actions, dtype=np.float32), STATE_KEY: np.asarray(ep.state, dtype=np.float32),
                "timestamp": (np.arange(t) / self.fps).astype(np.float32), "frame_index": np.arange(t),
                "episode_index": np.full(t, index), "index": np.arange(start, start + t), "task_index": np.full(t, task)}
        row: dict[str, Any] = {"episode_index": index, "tasks": [ep.task], "length": t}
        if self.data_bytes >= DATA_FILES_SIZE_IN_MB * 1024 * 1024:
            self.data_file, self.data_bytes = _next_file(*self.data_file), 0
        row.update({"data/chunk_index": self.data_file[0], "data/file_index": self.data_file[1],
                    "dataset_from_index": start, "dataset_to_index": start + t})
        self.data_bytes += sum(np.asarray(v).nbytes for v in cols.values())
        self.data_rows.append((*self.data_file, t))
        stats = {}
        for cam, video in self.videos.items():
            frames = ep.frames(cam)
            if self.source_size != self.image_size:
                from gdbench.models.gaussiandream.data import resize_frames

                frames = resize_frames(frames, self.image_size[0])
            row.update(video.add(frames))
            stats[self.layout.cameras[cam]] = _image_stats(frames)
            self.image_stats[cam].append(stats[self.layout.cameras[cam]])
        for k, v in cols.items():
            self.columns[k].append(v)
            stats[k] = feature_stats(v if v.ndim > 1 else v[:, None])
        row.update({f"stats/{k}/{s}": np.asarray(v).tolist() for k, st in stats.items() for s, v in st.items()})
        row.update({"meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0})
        self.episodes.append(row)
        self.provenance["episodes"].append({"episode_index": index, **ep.source})
        return index

    def features(self) -> dict[str, Any]:
        h, w = self.image_size
        out: dict[str, Any] = {
            key: {"dtype": "video", "shape": [h, w, 3], "names": ["height", "width", "channels"],
                  "info": self.videos[cam].info()} for cam, key in self.layout.cameras.items()}
        states, actions = self.layout.state_names, self.layout.action_names
        out[STATE_KEY] = {"dtype": "float32", "shape": [len(states)], "names": list(states)}
        out[ACTION_KEY] = {"dtype": "float32", "shape": [len(actions)], "names": list(actions)}
        out["timestamp"] = {"dtype": "float32", "shape": [1], "names": None}
        for k in INDEX_KEYS[1:]:
            out[k] = {"dtype": "int64", "shape": [1], "names": None}
        return out

    def _write_data(self) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        cols = {k: np.concatenate(v) for k, v in self.columns.items()}
        at = 0
        files: dict[tuple[int, int], list[tuple[int, int]]] = {}
        for chunk, file, t in self.data_rows:
            files.setdefault((chunk, file), []).append((at, at + t))
            at += t
        for (chunk, file), spans in files.items():
            lo, hi = spans[0][0], spans[-1][1]
            arrays = {}
            for k, v in cols.items():
                part = v[lo:hi]
                if part.ndim == 2:
                    arrays[k] = pa.FixedSizeListArray.from_arrays(pa.array(part.reshape(-1)), part.shape[1])
                else:
                    arrays[k] = pa.array(part)
            path = self.tmp / DATA_PATH.format(chunk_index=chunk, file_index=file)
            path.parent.mkdir(parents=True, exist_ok=True)
            pq.write_table(pa.table(arrays), path, compression="snappy")

    def _write_meta(self) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        meta = self.tmp / "meta"
        (meta / "episodes/chunk-000").mkdir(parents=True, exist_ok=True)
        tasks = sorted(self.tasks, key=self.tasks.__getitem__)
        # the task strings are the table's (pandas) index, as LeRobot reads meta/tasks.parquet
        pandas_meta = {"index_columns": ["__index_level_0__"], "column_indexes": [], "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64",
             "metadata": None},
            {"name": None, "field_name": "__index_level_0__", "pandas_type": "unicode", "numpy_type": "object",
             "metadata": None}], "creator": {"library": "pyarrow", "version": pa.__version__}}
        table = pa.table({"task_index": pa.array(range(len(tasks)), pa.int64()), "__index_level_0__": pa.array(tasks)})
        pq.write_table(table.replace_schema_metadata({"pandas": json.dumps(pandas_meta)}), self.tmp / TASKS_PATH)
        pq.write_table(pa.Table.from_pylist(self.episodes), self.tmp / EPISODES_PATH.format(chunk_index=0, file_index=0))
        stats = {self.layout.cameras[cam]: _pooled(s) for cam, s in self.image_stats.items()}
        for k, v in self.columns.items():
            whole = np.concatenate(v)
            stats[k] = feature_stats(whole if whole.ndim > 1 else whole[:, None])
        (meta / "stats.json").write_text(json.dumps(_jsonable(stats), indent=2))
        info = {"codebase_version": CODEBASE_VERSION, "robot_type": self.robot_type,
                "total_episodes": len(self.episodes), "total_frames": self.total_frames,
                "total_tasks": len(self.tasks), "chunks_size": CHUNKS_SIZE,
                "data_files_size_in_mb": DATA_FILES_SIZE_IN_MB, "video_files_size_in_mb": VIDEO_FILES_SIZE_IN_MB,
                "fps": self.fps, "splits": {"train": f"0:{len(self.episodes)}"}, "data_path": DATA_PATH,
                "video_path": VIDEO_PATH, "features": self.features()}
        (meta / "info.json").write_text(json.dumps(info, indent=4))
        (meta / "gdbench.json").write_text(json.dumps(self.provenance, indent=2))

    def close(self) -> Path:
        """Finish the videos, write the tables and metadata and move the dataset to ``root``."""
        for v in self.videos.values():
            v.close()
        if not self.episodes:
            self.abort()
            raise DataError(f"no episodes to write into {self.root}")
        self._write_data()
        self._write_meta()
        check_new_dataset(self.root)  # nobody made it meanwhile
        os.replace(self.tmp, self.root)
        return self.root

    def abort(self) -> None:
        for v in self.videos.values():
            try:
                v.close()
            except Exception:  # noqa: BLE001, S110 - discarding a partial dataset; its first error is raised
                pass
        shutil.rmtree(self.tmp, ignore_errors=True)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, kind: type[BaseException] | None, *_: object) -> None:
        if kind is None:
            self.close()
        else:
            self.abort()


# ---------------------------------------------------------------------------- from HDF5 demos


def _demo_names(data: Any) -> list[str]:
    return sorted((k for k in data if k.startswith("demo_") and k[5:].isdigit()), key=lambda k: int(k[5:]))


def demo_file_info(path: Path) -> dict[str, Any]:
    """What an export needs to know of a ``gdbench demos`` file before reading its frames: suite, task,
    image size, control rate, orientation, demo count."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            if "data" not in f:
                raise DataError(f"{path} is not a gdbench demo file (no data group)")
            data = f["data"]
            env = json.loads(data.attrs.get("env_args", "{}"))
            return {"suite": str(data.attrs.get("suite", "")), "task": str(data.attrs.get("task", "")),
                    "image_size": int(data.attrs.get("image_size", 0)),
                    "layout": str(data.attrs.get("layout", "libero")),
                    "fps": int(env.get("env_kwargs", {}).get("control_freq", 20)),
                    "orientation": str(data.attrs.get("image_orientation", "raw")), "demos": len(_demo_names(data))}
    except OSError as e:
        raise DataError(f"{path} is not a readable HDF5 file: {e}") from None


def read_demo_episodes(path: Path) -> Iterator[Episode]:
    """The demos of a ``gdbench demos`` HDF5 file as :class:`Episode` s, in demo order."""
    import h5py

    with h5py.File(path, "r") as f:
        data = f["data"]
        orientation = str(data.attrs.get("image_orientation", "raw"))
        layout = get_layout(str(data.attrs.get("layout", "libero")))
        for name in _demo_names(data):
            d = data[name]
            t = int(d.attrs.get("num_samples", len(d["actions"])))
            obs = d["obs"]
            if layout.name == "libero":
                state = np.concatenate([obs["ee_pos"][:t], obs["ee_ori"][:t], obs["gripper_states"][:t]], axis=1)
            else:  # the package's state observation, of which LeRobot's env hands a policy the first values
                state = obs["state"][:t, : len(layout.state_names)]
            yield Episode(task=str(d.attrs.get("instruction", data.attrs.get("instruction", ""))),
                          actions=d["actions"][:t], state=state, layout=layout.name,
                          images={cam: obs[f"{cam}_rgb"][:t] for cam in layout.cameras}, orientation=orientation,
                          source={"file": Path(path).name, "suite": str(data.attrs.get("suite", "")),
                                  "task": str(data.attrs.get("task", "")), "demo": name,
                                  "seed": int(d.attrs["seed"]) if "seed" in d.attrs else None})


def demo_files(paths: Sequence[Path]) -> list[Path]:
    """The demo files named or found under ``paths`` (``*.hdf5``, sidecar files left out)."""
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            out += sorted(f for f in p.rglob("*.hdf5") if not f.name.endswith(".sidecars.hdf5"))
        elif p.is_file():
            out.append(p)
        else:
            raise DataError(f"{p} does not exist")
    return list(dict.fromkeys(out))


def export_lerobot(paths: Sequence[Path], root: Path, codec: str = "h264",
                   progress: Callable[[int], None] | None = None, image_size: int | None = None) -> Path:
    """Write the demos of the ``gdbench demos`` files (or folders of them) ``paths`` as one LeRobot
    dataset at ``root`` (which must not exist): one task per instruction, episodes file by file.
    ``image_size``: frames resized down to it (area average; recorded in ``meta/gdbench.json`` as
    ``resized_from``, which the lerobot card reads to resize alike at inference)."""
    check_export_deps(codec)
    check_new_dataset(root)
    files = demo_files(paths)
    if not files:
        raise DataError(f"no demo files (*.hdf5) in {', '.join(map(str, paths))}; record some with `gdbench demos`")
    infos = {f: demo_file_info(f) for f in files}
    empty = [str(f) for f, i in infos.items() if i["demos"] == 0]
    if empty:
        raise DataError(f"no demos in {', '.join(empty)}")
    for key in ("layout", "image_size", "fps"):
        values = {i[key] for i in infos.values()}
        if len(values) > 1:
            raise DataError(f"one dataset has one {key.replace('_', ' ')}; these files differ: " + ", ".join(
                f"{f.name}: {i[key]}" for f, i in infos.items()))
    first = next(iter(infos.values()))
    size = first["image_size"]
    provenance = {"source": "gdbench demos", "suites": sorted({i["suite"] for i in infos.values()})}
    out = int(image_size or size)
    with LeRobotWriter(root, first["fps"], (out, out), codec=codec, provenance=provenance,
                       layout=first["layout"], source_size=(size, size)) as w:
        for f in files:
            for ep in read_demo_episodes(f):
                w.add(ep)
                if progress is not None:
                    progress(1)
    return root
