"""The env contract the episode runner relies on, beyond ``gymnasium.Env``.

Every family's env (:class:`gdbench.sim.env.GdbenchEnv`, :class:`gdbench.sim.kitchen_env.KitchenEnv`,
:class:`gdbench.sim.metaworld_env.MetaWorldTaskEnv`) implements :class:`TaskEnv`: the runner restores
a frozen trial without rendering, advances physics without building an observation, observes only
the cameras a policy reads, and renders views for recorders without touching physics.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np
from gymnasium import spaces

# (goal terms (predicate, subject, target, region), object facts): what TaskInfo.goal / .objects hold
Facts = tuple[tuple[tuple[str, str, str, str], ...], dict[str, dict[str, Any]]]


@runtime_checkable
class TaskEnv(Protocol):
    """What :mod:`gdbench.protocol.episode` and the recorders call on a task's env."""

    action_space: spaces.Box
    noop_action: np.ndarray  # the settle action (the arm held still, the gripper open)
    view_cameras: tuple[str, ...]  # what videos and recordings show
    max_episode_steps: int

    def restore_trial(self, options: dict[str, Any] | None = None) -> dict[str, Any]:
        """Start from ``{"trial": i}`` (or ``{"state": s}``) without rendering; returns the ``info``."""
        ...

    def will_observe(self, cameras: tuple[str, ...]) -> None:
        """The frames of ``cameras`` after the next restore or step will be read. An env that renders
        on :meth:`observe` ignores it; one whose frames are sampled inside the step (the official
        LIBERO's) renders them during that step only."""
        ...

    def task_facts(self) -> Facts | None:
        """The task's goal terms and object geometry as the env measured them in its own scene (the
        official LIBERO's, from the benchmark's BDDL and meshes), for privileged policies; ``None``
        when the task spec describes them (gdbench's own scenes: ``TaskSpec.goal_terms`` and
        ``object_facts``)."""
        ...

    def advance(self, action: np.ndarray) -> tuple[float, bool, bool, dict[str, Any]]:
        """One control step and the goal check, no observation: (reward, terminated, truncated, info)."""
        ...

    def observe(self, cameras: tuple[str, ...] | None = None) -> dict[str, Any]:
        """The observation, rendering only ``cameras`` (``()``: none)."""
        ...

    def render_views(self, cameras: tuple[str, ...], image_size: int | None = None,
                     depth: bool = False) -> dict[str, np.ndarray]:
        """``<camera>_image`` (and ``_depth``) renders for recorders; physics untouched."""
        ...

    def eef_position(self) -> np.ndarray: ...

    def state_hash(self) -> str: ...

    @property
    def steps(self) -> int: ...

    @property
    def init_state_hash(self) -> str: ...

    def close(self) -> None: ...
