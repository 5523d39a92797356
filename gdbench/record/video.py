"""Episode videos: agent view and wrist view side by side, instruction and outcome overlaid.

Frames are the hook's views (both cameras at 128 x 128, every 2nd control step, so 10 fps),
turned upright, scaled 2x and composed into one 512 x 312 picture: the instruction in a band on
top, the step, subgoals held and the outcome in a band below. They are kept in memory (about
11 MB for a 220-step episode) and written when the outcome is known, as
``<run_dir>/videos/<suite>/<task>/trial_003_<success|failure|error>.mp4`` (OpenCV ``mp4v``).
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from gdbench.paths import episode_video_path

if TYPE_CHECKING:
    from gdbench.protocol.results import EpisodeResult
    from gdbench.sim.contract import TaskEnv
    from gdbench.suites.spec import TaskSpec

CONTROL_HZ = 20
SCALE = 2
BAND = 28  # pixels of each text band
_TRIAL_FILE = re.compile(r"^trial_(\d+)_(success|failure|error)\.mp4$")


def outcome_name(result: EpisodeResult) -> str:
    """``success``, ``failure`` or ``error`` (the word in a video's file name)."""
    return "error" if result.error is not None else "success" if result.success else "failure"


def compose_frame(views: dict[str, np.ndarray], instruction: str, status: str, outcome: str) -> np.ndarray:
    """One BGR video frame: upright agent view | wrist view, text bands above and below."""
    tiles = [cv2.resize(np.ascontiguousarray(views[k][::-1]), None, fx=SCALE, fy=SCALE,
                        interpolation=cv2.INTER_NEAREST)
             for k in views if k.endswith("_image")]  # the env's view cameras, in order
    body = np.concatenate(tiles, axis=1)
    h, w = body.shape[:2]
    frame = np.zeros((h + 2 * BAND, w, 3), np.uint8)
    frame[BAND:BAND + h] = body
    font = cv2.FONT_HERSHEY_SIMPLEX
    text = _fit(instruction, font, 0.45, w - 12)
    cv2.putText(frame, text, (6, BAND - 9), font, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    cv2.putText(frame, status, (6, h + 2 * BAND - 9), font, 0.45, (220, 220, 220), 1, cv2.LINE_AA)
    color = {"success": (0, 200, 0), "failure": (0, 0, 230), "error": (0, 140, 255)}.get(outcome.split(":")[0], (255, 255, 255))
    label = outcome.upper()
    (tw, _), _ = cv2.getTextSize(label, font, 0.55, 2)
    cv2.putText(frame, label, (w - tw - 6, h + 2 * BAND - 8), font, 0.55, color, 2, cv2.LINE_AA)
    return cv2.cvtColor(frame, cv2.COLOR_RGB2BGR)


def _fit(text: str, font: int, scale: float, width: int) -> str:
    while text and cv2.getTextSize(text, font, scale, 1)[0][0] > width:
        text = text[:-4] + "..."
    return text


def write_mp4(path: Path, frames: list[np.ndarray], fps: float) -> None:
    """Write BGR frames as an mp4 (``mp4v``), via a temporary file renamed into place."""
    if not frames:
        raise ValueError(f"no frames to write to {path}")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.part.mp4")
    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    if not writer.isOpened():
        raise OSError(f"OpenCV cannot open a video writer for {tmp}")
    try:
        for f in frames:
            writer.write(f)
    finally:
        writer.release()
    os.replace(tmp, path)


def video_info(path: Path) -> tuple[int, int, int, float]:
    """(frames, width, height, fps) of a video, read back with OpenCV."""
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise OSError(f"cannot open video {path}")
        n = 0
        while cap.read()[0]:
            n += 1
        return (n, int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)),
                float(cap.get(cv2.CAP_PROP_FPS)))
    finally:
        cap.release()


def prune_videos(video_dir: Path, keep: int) -> list[Path]:
    """Keep the videos of the ``keep`` lowest trials in a task's folder; returns the removed files.

    Which videos survive depends only on the trials that qualified, never on the order in which
    workers finished them.
    """
    if not video_dir.is_dir():
        return []
    found = sorted((int(m.group(1)), p) for p in video_dir.iterdir() if (m := _TRIAL_FILE.match(p.name)))
    removed = [p for _, p in found[keep:]]
    for p in removed:
        p.unlink(missing_ok=True)
    return removed


class VideoRecorder:
    """Collects an episode's views and writes its mp4 at the end (only failures, or every episode)."""

    depth = False

    def __init__(self, run_dir: str | Path, failures_only: bool = False, every: int | None = None) -> None:
        from gdbench.record.frames import FRAME_EVERY

        self.run_dir = Path(run_dir)
        self.failures_only = failures_only
        self.every = int(every or FRAME_EVERY)
        self.views: list[tuple[int, dict[str, np.ndarray]]] = []
        self.held: list[int] = []
        self.n_goals = 0
        self.instruction = ""
        self.key: tuple[str, str, int] = ("", "", 0)
        self._held = 0

    def start(self, env: TaskEnv, task: TaskSpec, trial: int) -> None:
        self.views, self.held = [], []
        self.instruction, self.key = task.instruction, (task.suite, task.name, trial)
        self.n_goals = len(getattr(task, "goal", ()))  # an official task's goal is its BDDL's: counted per step
        self._held = 0

    def wants_frame(self, step: int) -> bool:
        return step % self.every == 0

    def on_frame(self, step: int, views: dict[str, np.ndarray]) -> None:
        self.views.append((step, {k: v for k, v in views.items() if k.endswith("_image")}))
        self.held.append(self._held)

    def on_query(self, step: int, obs: dict[str, Any], actions: np.ndarray) -> None:
        pass

    def on_step(self, env: TaskEnv, step: int, action: np.ndarray, info: dict[str, Any]) -> None:
        self._held = sum(bool(v) for v in info["subgoals"].values())
        self.n_goals = len(info["subgoals"])

    def finish(self, result: EpisodeResult) -> Path | None:
        outcome = outcome_name(result)
        suite, task, trial = self.key
        for old in episode_video_path(self.run_dir, suite, task, trial, "x").parent.glob(f"trial_{trial:03d}_*.mp4"):
            old.unlink()  # a resumed episode's earlier (error) video
        if (self.failures_only and outcome == "success") or not self.views:
            return None
        label = outcome if result.error is None else f"error: {result.error.type}"
        frames = [compose_frame(v, self.instruction, f"step {s}  subgoals {h}/{self.n_goals}", label)
                  for (s, v), h in zip(self.views, self.held, strict=True)]
        frames += frames[-1:] * (CONTROL_HZ // self.every)  # hold the last frame for a second
        path = episode_video_path(self.run_dir, suite, task, trial, outcome)
        write_mp4(path, frames, CONTROL_HZ / self.every)
        self.views = []
        return path

    def abort(self) -> None:
        self.views = []
