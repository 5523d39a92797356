"""One task's frozen trials served over a pipe, for a harness in another interpreter (``lerobot-eval``).

``lerobot_env_gdbench`` (``integrations/lerobot_env_gdbench``: LeRobot's interpreter, Python 3.12 and
numpy 2) cannot import gdbench, so its gymnasium env starts this program with gdbench's interpreter
(``python -m gdbench.protocol.env_server``) and drives it in the frames of
:mod:`gdbench.policies.pipe`. Each episode is gdbench's own: :func:`gdbench.protocol.episode.episode_steps`
restores frozen trial ``i``, settles, renders only the cameras asked for, encodes every observation
with the convention asked for (``lerobot_libero``, ``lerobot_metaworld``: what LeRobot's own env for the
benchmark gives a policy), checks each action, and decides success and the step budget. The other
harness only chooses the actions, one per step.

Requests ``(method, kwargs)``, replies ``("ok", value)`` or ``("error", type, message, traceback)``:

- ``open(suite, task, convention, cameras, image_size, log="")``: builds the task's env once; returns
  the instruction, the step budget (settle steps excluded), the number of frozen trials, the action
  size and the convention's keys. ``log``: a file to which each finished episode appends a JSON line
  (trial, success, steps, init and final state hashes, as gdbench's ``episodes.jsonl`` has them).
- ``reset(trial)``: starts trial ``trial``; returns its first observation.
- ``step(action)``: executes one action; returns ``{"obs", "done", "success", "steps", "error"}``
  (``obs`` the next observation, the last one again once the episode is over).
- ``close()``.
"""

from __future__ import annotations

import json
import os
import sys
import traceback
from collections.abc import Generator
from typing import Any

import numpy as np

from gdbench.policies import pipe
from gdbench.policies.base import Requirements
from gdbench.policies.conventions import get_convention
from gdbench.protocol.episode import Query, Reply, episode_steps
from gdbench.protocol.results import EpisodeResult


class TaskServer:
    """One task's env and the episode in progress."""

    def __init__(self) -> None:
        self.env: Any = None
        self.task: Any = None
        self.req: Requirements | None = None
        self.gen: Generator[Query, Reply, EpisodeResult] | None = None
        self.last: dict[str, Any] = {}
        self.trials = 0
        self.log = ""

    def open(self, suite: str, task: str, convention: str, cameras: list[str], image_size: int,
             log: str = "") -> dict[str, Any]:
        from gdbench.families import family_of, open_task
        from gdbench.protocol.episode import check_policy_fits

        spec, states = open_task(suite, task)
        family = family_of(spec)
        self.req = Requirements(cameras=tuple(cameras), image_size=int(image_size), convention=convention,
                                replan_every=1)
        check_policy_fits(self.req, family.name)
        self.close()
        self.task, self.trials, self.log = spec, len(states), log
        self.env = family.build_env(spec, init_states=states, cameras=self.req.cameras,
                                    image_size=self.req.image_size)
        conv = get_convention(convention)
        return {"instruction": spec.instruction, "max_steps": int(spec.max_steps), "trials": len(states),
                "action_dim": int(family.robot.action_dim), "settle_steps": int(spec.settle_steps),
                "keys": {c: conv.camera_keys[c] for c in cameras}, "state_key": conv.state_key,
                "state_dim": int(conv.state_dim or family.robot.state_dim), "family": family.name}

    def _next(self, reply: Reply | None) -> dict[str, Any]:
        assert self.gen is not None
        try:
            kind, payload = next(self.gen) if reply is None else self.gen.send(reply)
            while kind == "reset":
                kind, payload = self.gen.send(Reply(None, 0.0))
        except StopIteration as stop:
            result: EpisodeResult = stop.value
            self.gen = None
            err = None if result.error is None else f"{result.error.type} ({result.error.where}): {result.error.message}"
            if self.log:
                self._log(result)
            return {"obs": self.last, "done": True, "success": bool(result.success), "steps": int(result.steps),
                    "error": err}
        self.last = payload
        return {"obs": payload, "done": False, "success": False, "steps": int(self.env.steps), "error": None}

    def _log(self, result: EpisodeResult) -> None:
        """One JSON line per finished episode (what gdbench's episodes.jsonl says of it), appended whole."""
        line = json.dumps({"suite": result.suite, "task": result.task, "trial": result.trial,
                           "success": result.success, "steps": result.steps, "init_state_hash": result.init_state_hash,
                           "final_state_hash": result.final_state_hash, "instruction": result.instruction,
                           "error": None if result.error is None else result.error.message})
        with open(self.log, "a", encoding="utf-8") as f:
            f.write(line + "\n")

    def reset(self, trial: int) -> dict[str, Any]:
        if self.env is None or self.req is None:
            raise RuntimeError("open a task before reset")
        if not 0 <= int(trial) < self.trials:
            raise ValueError(f"trial {trial}: {self.task.suite}/{self.task.name} has {self.trials} frozen trials "
                             f"(valid: 0 to {self.trials - 1}); ask for at most that many episodes")
        self.gen = episode_steps(self.env, self.req, self.task, int(trial), "lerobot-eval")
        out = self._next(None)
        if out["done"]:
            raise RuntimeError(f"trial {trial} ended before its first action: {out['error'] or 'at once'}")
        return out["obs"]

    def step(self, action: Any) -> dict[str, Any]:
        if self.gen is None:
            return {"obs": self.last, "done": True, "success": False, "steps": 0, "error": "no episode in progress"}
        return self._next(Reply(np.asarray(action, dtype=np.float64).reshape(1, -1), 0.0))

    def close(self) -> None:
        if self.env is not None:
            self.env.close()
        self.env = self.gen = None


def main() -> None:
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # anything printed goes to stderr; frames to the original stdout
    sys.stdout = sys.stderr
    server = TaskServer()
    while True:
        try:
            method, kwargs = pipe.read_frame(sys.stdin.buffer)
        except EOFError:
            server.close()
            return
        try:
            if method == "close":
                server.close()
                pipe.write_frame(out, ("ok", None))
                return
            if method not in ("open", "reset", "step"):
                raise ValueError(f"unknown method {method!r}; valid: open, reset, step, close")
            pipe.write_frame(out, ("ok", getattr(server, method)(**kwargs)))
        except Exception as e:  # noqa: BLE001 - every error goes back to the other harness
            pipe.write_frame(out, ("error", type(e).__name__, str(e), traceback.format_exc()))


if __name__ == "__main__":
    main()
