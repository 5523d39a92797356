"""Meta-World's own scripted expert for each task (``metaworld.policies.ENV_POLICY_MAP``).

The package ships one hand-written policy per v3 task that maps the 39-D state observation to a
4-D action. gdbench wraps them behind the common :class:`gdbench.policies.base.Policy` protocol:
no cameras, the state only, one action per query (the experts are closed-loop controllers).
Each expert is stateless, so an episode depends only on its trial.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from gdbench.policies.base import PolicyError, Requirements, TaskInfo


class MetaWorldExpert:
    """The package's scripted policy for the task's Meta-World env."""

    requirements = Requirements(cameras=(), privileged=False, replan_every=1)
    families = ("metaworld",)  # the suite families it can act in

    def __init__(self) -> None:
        try:
            from metaworld.policies import ENV_POLICY_MAP
        except ImportError as e:
            raise ValueError(f"the metaworld-expert policy needs the 'metaworld' package ({e})") from None
        self._map = ENV_POLICY_MAP
        self._policy: Any = None

    def reset(self, task: TaskInfo) -> None:
        if task.env not in self._map:
            raise PolicyError(f"metaworld-expert has no scripted policy for task {task.suite}/{task.task} "
                              f"(env {task.env!r}); it only drives Meta-World suites")
        self._policy = self._map[task.env]()

    def act(self, obs: dict[str, Any]) -> np.ndarray:
        with warnings.catch_warnings():  # the experts warn when their gains saturate the action
            warnings.simplefilter("ignore", UserWarning)
            a = self._policy.get_action(np.asarray(obs["state"]))
        return np.asarray(a, dtype=np.float64)[None]

    def close(self) -> None:
        self._policy = None
