"""The pipe loop: requests on stdin, replies on the process's original stdout (see :mod:`..wire`)."""

from __future__ import annotations

import os
import sys
import traceback
from typing import Any

from ..wire import read_frame, write_frame
from .benchmark import describe, init_states, versions
from .scene import LiberoScene

SCENE_METHODS = ("restore", "step", "observe", "render_views", "sim_state", "eef_position", "render_counts",
                 "facts", "sample_init_state", "demo_frame", "model_builds")


class Session:
    """What the pipe drives: one task's scene at a time, plus the benchmark-wide queries."""

    def __init__(self) -> None:
        self.scene: LiberoScene | None = None

    def handle(self, method: str, kwargs: dict[str, Any]) -> Any:
        if method == "ping":
            return "pong"
        if method == "versions":
            return versions()
        if method == "describe":
            return describe(**kwargs)
        if method == "init_states":
            return init_states(**kwargs)
        if method == "open":
            self.close()
            self.scene = LiberoScene(**kwargs)
            return {"prompt": self.scene.prompt, "trials": len(self.scene.init_states),
                    "state_size": int(self.scene.init_states.shape[1])}
        if self.scene is None:
            raise RuntimeError(f"{method} before open")
        if method in SCENE_METHODS:
            return getattr(self.scene, method)(**kwargs)
        raise KeyError(f"unknown method {method!r}")

    def close(self) -> None:
        if self.scene is not None:
            self.scene.close()
            self.scene = None


def die_with_parent() -> None:
    """Ask Linux to end this process when the gdbench process driving it dies (a killed run leaves no
    simulator behind holding its memory); elsewhere the closed pipe ends it at the next request."""
    if sys.platform.startswith("linux"):
        import ctypes
        import signal

        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass


def main() -> int:
    die_with_parent()
    replies = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # whatever the benchmark prints goes to stderr, never into the reply pipe
    sys.stdout = sys.stderr
    requests = sys.stdin.buffer
    session = Session()
    try:
        while True:
            try:
                method, kwargs = read_frame(requests)
            except EOFError:
                return 0
            if method == "close":
                session.close()
                write_frame(replies, ("ok", None))
                return 0
            try:
                reply = ("ok", session.handle(method, kwargs))
            except Exception as e:  # noqa: BLE001 - every error goes back to the run, which records it
                reply = ("error", type(e).__name__, str(e), traceback.format_exc(limit=12))
            write_frame(replies, reply)
    finally:
        session.close()
