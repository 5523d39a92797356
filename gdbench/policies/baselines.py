"""Baseline policies: random (the floor), no-op (the arm holds still), replay (a determinism check).

``replay`` replays the actions a stored run recorded for each episode (``actions/`` in the run
directory): evaluated on the same trials it must reproduce the recorded outcome exactly, step
for step; a replay that needs more actions than were recorded has diverged and ends in an error.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from gdbench.paths import episode_actions_path
from gdbench.policies.base import PolicyError, Requirements, TaskInfo

NOOP_ACTION = np.array([0, 0, 0, 0, 0, 0, -1.0])


class RandomPolicy:
    """Uniform random actions in [-1, 1], seeded per episode (a lower bound for every suite)."""

    requirements = Requirements(cameras=(), privileged=False, replan_every=5)

    def __init__(self, chunk: int = 5, seed: int = 0) -> None:
        if chunk < 5:
            raise ValueError(f"chunk must be >= replan_every (5), got {chunk}")
        self.chunk = int(chunk)
        self.rng = np.random.default_rng(seed)
        self.action_dim = 7

    def reset(self, task: TaskInfo) -> None:
        self.rng = np.random.default_rng(task.seed)
        self.action_dim = task.action_dim

    def act(self, obs: dict[str, Any]) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, (self.chunk, self.action_dim))

    def act_batch(self, obs: list[dict[str, Any]], tasks: list[TaskInfo], states: list[Any]) -> list[np.ndarray]:
        """Batched form: each episode draws from its own generator (kept in ``states``)."""
        return [st.uniform(-1.0, 1.0, (self.chunk, t.action_dim)) for st, t in zip(states, tasks, strict=True)]

    def batch_state(self, task: TaskInfo) -> Any:
        return np.random.default_rng(task.seed)

    def close(self) -> None:
        pass


class NoopPolicy:
    """Holds the arm still with the gripper open (what an episode looks like without a policy)."""

    def __init__(self, chunk: int = 5) -> None:
        self.requirements = Requirements(cameras=(), privileged=False, replan_every=min(5, int(chunk)))
        self.chunk = int(chunk)
        self.action = NOOP_ACTION

    def reset(self, task: TaskInfo) -> None:
        # the Panda's gripper is held open (-1); other robots (Meta-World's Sawyer) get zeros
        self.action = NOOP_ACTION if task.action_dim == 7 else np.zeros(task.action_dim)

    def act(self, obs: dict[str, Any]) -> np.ndarray:
        return np.tile(self.action, (self.chunk, 1))

    def close(self) -> None:
        pass


class ReplayPolicy:
    """Replays the recorded actions of a stored run, episode by episode (``run`` = its directory)."""

    def __init__(self, run: str = "", replan_every: int = 5) -> None:
        if not run:
            raise ValueError("replay needs params.run: the directory of a stored run (e.g. results/runs/<id>)")
        self.run_dir = Path(run)
        if not (self.run_dir / "actions").is_dir():
            raise ValueError(f"{self.run_dir} has no recorded actions (actions/); was it run with --save-actions?")
        self.requirements = Requirements(cameras=(), privileged=False, replan_every=int(replan_every))
        self.actions: np.ndarray = np.zeros((0, 7))
        self.index = 0
        self.where = ""

    def reset(self, task: TaskInfo) -> None:
        path = episode_actions_path(self.run_dir, task.suite, task.task, task.trial)
        if not path.is_file():
            raise PolicyError(f"{self.run_dir} recorded no actions for {task.suite}/{task.task} trial {task.trial}")
        with np.load(path) as z:
            self.actions = z["actions"]
        self.index, self.where = 0, f"{task.suite}/{task.task} trial {task.trial}"

    def act(self, obs: dict[str, Any]) -> np.ndarray:
        if self.index >= len(self.actions):
            raise PolicyError(f"replay of {self.where}: all {len(self.actions)} recorded actions used and the "
                              f"episode goes on: the replay diverged from the recording")
        chunk = self.actions[self.index:self.index + self.requirements.replan_every]
        self.index += len(chunk)
        return chunk

    def close(self) -> None:
        pass
