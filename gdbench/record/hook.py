"""The one recording hook the episode runner calls, shared by videos and rerun recordings.

:class:`RecordingHook` is what :func:`gdbench.protocol.episode.episode_steps` receives as its
``recorder``: ``start`` after the trial is restored, ``on_query`` with the raw observation and the
policy's action chunk, ``on_step`` after every control step with ``info`` (``subgoals``), and
``finish`` with the :class:`~gdbench.protocol.results.EpisodeResult`. It renders the camera views
its recorders want (both cameras at :data:`VIEW_SIZE`, every :data:`FRAME_EVERY` steps and the
last step, once for all of them) and isolates them: a recorder that raises is reported on stderr, its partial file is
removed and it is dropped for the rest of the episode; the episode itself never sees the error.
"""

from __future__ import annotations

import sys
import traceback
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from gdbench.record.frames import VIEW_SIZE

if TYPE_CHECKING:
    from gdbench.protocol.results import EpisodeResult
    from gdbench.sim.contract import TaskEnv
    from gdbench.suites.spec import TaskSpec

VIDEO_MODES = ("none", "failures", "all")
RECORD_MODES = ("none", "rerun")


class Recorder(Protocol):
    """One output of the hook (a video, a rerun recording)."""

    depth: bool  # whether its frames need depth

    def start(self, env: TaskEnv, task: TaskSpec, trial: int) -> None: ...

    def wants_frame(self, step: int) -> bool: ...

    def on_frame(self, step: int, views: dict[str, np.ndarray]) -> None: ...

    def on_query(self, step: int, obs: dict[str, Any], actions: np.ndarray) -> None: ...

    def on_step(self, env: TaskEnv, step: int, action: np.ndarray, info: dict[str, Any]) -> None: ...

    def finish(self, result: EpisodeResult) -> Path | None: ...

    def abort(self) -> None: ...


class RecordingHook:
    """Drives a list of recorders through one episode (see the module docstring); never raises."""

    def __init__(self, recorders: list[Recorder], size: int = VIEW_SIZE) -> None:
        self.recorders = list(recorders)
        self.size = int(size)
        self.written: list[Path] = []
        self._framed = -1
        self._last = -1
        self._where = ""

    def start(self, env: TaskEnv, task: TaskSpec, trial: int) -> None:
        self._framed, self._last, self.written = -1, -1, []
        self._where = f"{task.suite}/{task.name} trial {trial}"
        self._each("start", env, task, trial)

    def on_query(self, env: TaskEnv, step: int, obs: dict[str, Any], actions: np.ndarray) -> None:
        self._frame(env, step)
        self._each("on_query", step, obs, actions)

    def on_step(self, env: TaskEnv, step: int, action: np.ndarray, info: dict[str, Any]) -> None:
        self._last = step
        self._each("on_step", env, step, action, info)
        self._frame(env, step)

    def finish(self, env: TaskEnv, result: EpisodeResult) -> None:
        if self._last >= 0:
            self._frame(env, self._last, force=True)  # the final state is always in the recordings
        for rec in list(self.recorders):
            path = self._call(rec, "finish", result)
            if isinstance(path, Path):
                self.written.append(path)
        self.recorders = []

    # ------------------------------------------------------------------ internals
    def _frame(self, env: TaskEnv, step: int, force: bool = False) -> None:
        if step <= self._framed:
            return
        wanting = [r for r in self.recorders if force or r.wants_frame(step)]
        if not wanting:
            return
        self._framed = step
        try:
            views = env.render_views(env.view_cameras, self.size, depth=any(r.depth for r in wanting))
        except Exception:  # noqa: BLE001 - a render failure ends the recordings, never the episode
            for rec in wanting:
                self._drop(rec, "render")
            return
        for rec in wanting:
            self._call(rec, "on_frame", step, views)

    def _each(self, method: str, *args: Any) -> None:
        for rec in list(self.recorders):
            self._call(rec, method, *args)

    def _call(self, rec: Recorder, method: str, *args: Any) -> Any:
        try:
            return getattr(rec, method)(*args)
        except Exception:  # noqa: BLE001 - reported, the episode result is kept
            self._drop(rec, method)
            return None

    def _drop(self, rec: Recorder, method: str) -> None:
        exc = traceback.format_exc(limit=4).strip().splitlines()
        print(f"gdbench: warning: {type(rec).__name__} failed in {method} for {self._where} "
              f"({exc[-1] if exc else 'unknown error'}); the episode result is kept, its recording is not",
              file=sys.stderr, flush=True)
        try:
            rec.abort()
        except Exception as e:  # noqa: BLE001 - best effort clean-up of a partial file
            print(f"gdbench: warning: could not clean up after {type(rec).__name__}: {e}", file=sys.stderr)
        if rec in self.recorders:
            self.recorders.remove(rec)


def make_hook(run_dir: str | Path, suite: str, task: str, trial: int, video: str = "none", video_max: int = 5,
              record: str = "none") -> RecordingHook | None:
    """The hook a worker passes to one episode, or ``None`` when nothing is recorded for it.

    With ``video="all"`` only trials ``< video_max`` are rendered (the lowest trials of each task,
    whatever the worker count); with ``"failures"`` every episode is rendered and written if it is
    not a success, and :func:`gdbench.record.video.prune_videos` keeps the ``video_max`` lowest
    trials afterwards.
    """
    if video not in VIDEO_MODES:
        raise ValueError(f"video mode must be one of {', '.join(VIDEO_MODES)}, got {video!r}")
    if record not in RECORD_MODES:
        raise ValueError(f"record mode must be one of {', '.join(RECORD_MODES)}, got {record!r}")
    recorders: list[Recorder] = []
    if video == "all" and trial < video_max or video == "failures":
        from gdbench.record.video import VideoRecorder

        recorders.append(VideoRecorder(run_dir, failures_only=video == "failures"))
    if record == "rerun":
        from gdbench.paths import episode_recording_path
        from gdbench.record.rerun_rec import RerunRecorder

        recorders.append(RerunRecorder(episode_recording_path(run_dir, suite, task, trial)))
    return RecordingHook(recorders) if recorders else None
