"""rerun recordings: one ``.rrd`` per episode (rerun-sdk 0.22, imported only when recording).

Timeline ``step`` (policy control steps after the settle steps). Entities:

- ``episode`` (static text): suite, task, trial, instruction; ``instruction`` (static text)
- ``cameras/agentview``, ``cameras/robot0_eye_in_hand``: RGB (JPEG), upright, 128 x 128, every 2nd step
- ``depth/<camera>``: depth in metres, on the same frames, when the env renders depth (a policy
  that asks for depth)
- ``world/eef`` (point, every step) and ``world/eef_trajectory`` (the path so far as a line strip,
  every 2nd step and at the end): the end effector in 3D (world frame, metres)
- ``action/<dx|dy|dz|rx|ry|rz|gripper>`` (Meta-World: ``dx|dy|dz|gripper``): the executed action, one scalar each, every step (sent
  as columns when the episode ends: one chunk per entity, not one per step)
- ``action_chunk``: the policy's whole chunk (tensor ``chunk x 7``) at each query step
- ``subgoals/<predicate>``: 1 or 0 every step (as columns, like the actions)
- ``outcome`` (text log) and ``outcome/success`` (scalar) at the last step; ``outcome/result``
  (static text): the episode record as JSON.

Written to ``<file>.part`` and renamed when the episode is finished, so a recording that exists
is complete. Read it back with ``rerun.dataframe.load_recording(path)``.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from gdbench.protocol.results import EpisodeResult
    from gdbench.sim.contract import TaskEnv
    from gdbench.suites.spec import TaskSpec

APPLICATION_ID = "gdbench"
TIMELINE = "step"
JPEG_QUALITY = 90  # camera images are stored as JPEG (about 10x smaller than raw RGB)
ACTION_NAMES = ("dx", "dy", "dz", "rx", "ry", "rz", "gripper")
ACTION_NAMES_4 = ("dx", "dy", "dz", "gripper")  # Meta-World's Sawyer


def entity_name(text: str) -> str:
    """A predicate's text as one entity-path part: ``On(bowl, plate)`` -> ``On_bowl_plate``."""
    return re.sub(r"[^A-Za-z0-9_]+", "_", text).strip("_") or "predicate"


class RerunRecorder:
    """Streams one episode into a rerun recording file (see the module docstring for the entities)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.tmp = self.path.with_name(self.path.name + ".part")
        self.depth = False
        self.rec: Any = None
        self.trajectory: list[np.ndarray] = []
        self.step = 0
        self.steps: list[int] = []  # per-step scalars, sent as columns at the end (one chunk each)
        self.actions: list[np.ndarray] = []
        self.subgoals: dict[str, list[float]] = {}

    def start(self, env: TaskEnv, task: TaskSpec, trial: int) -> None:
        import rerun as rr

        self.depth = bool(env.depth)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = rr.new_recording(APPLICATION_ID, recording_id=f"{task.suite}/{task.name}/{trial}",
                                    make_default=False)
        self.rec.save(str(self.tmp))
        self.trajectory, self.step, self.steps, self.actions, self.subgoals = [], 0, [], [], {}
        meta = {"suite": task.suite, "task": task.name, "trial": trial, "instruction": task.instruction}
        self.rec.log("episode", rr.TextDocument(json.dumps(meta, indent=1)), static=True)
        self.rec.log("instruction", rr.TextDocument(task.instruction), static=True)
        self._log_eef(env)

    def wants_frame(self, step: int) -> bool:
        from gdbench.record.frames import FRAME_EVERY

        return step % FRAME_EVERY == 0

    def on_frame(self, step: int, views: dict[str, np.ndarray]) -> None:
        import rerun as rr

        self.rec.set_time_sequence(TIMELINE, step)
        for key, v in views.items():
            cam = key.rsplit("_", 1)[0]
            if key.endswith("_image"):
                self.rec.log(f"cameras/{cam}", rr.Image(np.ascontiguousarray(v[::-1])).compress(JPEG_QUALITY))
            elif key.endswith("_depth"):
                self.rec.log(f"depth/{cam}", rr.DepthImage(np.ascontiguousarray(v[::-1, :, 0]), meter=1.0))

    def on_query(self, step: int, obs: dict[str, Any], actions: np.ndarray) -> None:
        import rerun as rr

        self.rec.set_time_sequence(TIMELINE, step)
        self.rec.log("action_chunk", rr.Tensor(np.asarray(actions, dtype=np.float32), dim_names=("chunk", "action")))

    def on_step(self, env: TaskEnv, step: int, action: np.ndarray, info: dict[str, Any]) -> None:

        self.step = step
        self.steps.append(step)
        self.actions.append(np.asarray(action, dtype=np.float64).reshape(-1))
        for text, held in info["subgoals"].items():
            self.subgoals.setdefault(entity_name(text), []).append(1.0 if held else 0.0)
        self._log_eef(env, strip=step % 2 == 0)

    def _log_eef(self, env: TaskEnv, strip: bool = True) -> None:
        import rerun as rr

        pos = env.eef_position()
        self.trajectory.append(np.asarray(pos, dtype=np.float32).copy())
        self.rec.set_time_sequence(TIMELINE, self.step)
        self.rec.log("world/eef", rr.Points3D([self.trajectory[-1]], radii=0.01, colors=[255, 60, 60]))
        if strip:  # the path so far (every 2nd step: each strip holds the whole path)
            self.rec.log("world/eef_trajectory", rr.LineStrips3D([np.stack(self.trajectory)], radii=0.003,
                                                                 colors=[255, 160, 0]))

    def _send_scalars(self) -> None:
        import rerun as rr

        if not self.steps:
            return
        index = [rr.TimeSequenceColumn(TIMELINE, self.steps)]
        acts = np.stack(self.actions)
        names = ACTION_NAMES if acts.shape[1] == len(ACTION_NAMES) else ACTION_NAMES_4 if acts.shape[1] == 4 \
            else tuple(f"a{i}" for i in range(acts.shape[1]))
        for i, name in enumerate(names):
            rr.send_columns(f"action/{name}", index, rr.Scalar.columns(scalar=acts[:, i]), recording=self.rec)
        for name, values in self.subgoals.items():
            if len(values) == len(self.steps):
                rr.send_columns(f"subgoals/{name}", index, rr.Scalar.columns(scalar=values), recording=self.rec)

    def finish(self, result: EpisodeResult) -> Path:
        import rerun as rr

        self._log_eef_final()
        self._send_scalars()
        rec = self.rec
        rec.set_time_sequence(TIMELINE, self.step)
        if result.error is not None:
            text, level = f"error ({result.error.where}): {result.error.type}: {result.error.message}", "ERROR"
        else:
            text, level = ("success" if result.success else "failure") + f" after {result.steps} steps", "INFO"
        rec.log("outcome", rr.TextLog(text, level=level))
        rec.log("outcome/success", rr.Scalar(1.0 if result.success else 0.0))
        rec.log("outcome/result", rr.TextDocument(json.dumps(result.to_json(), indent=1)), static=True)
        self._close()
        os.replace(self.tmp, self.path)
        return self.path

    def _log_eef_final(self) -> None:
        import rerun as rr

        if self.trajectory:
            self.rec.set_time_sequence(TIMELINE, self.step)
            self.rec.log("world/eef_trajectory", rr.LineStrips3D([np.stack(self.trajectory)], radii=0.003,
                                                                 colors=[255, 160, 0]))

    def abort(self) -> None:
        self._close()
        self.tmp.unlink(missing_ok=True)

    def _close(self) -> None:
        if self.rec is not None:
            self.rec.flush()
            self.rec.disconnect()
            self.rec = None
