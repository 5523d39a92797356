"""The env contract: what the episode runner, the recorders and Gymnasium call on a task's env.

Every family's env (:class:`gdbench.sim.env.GdbenchEnv` and its :class:`gdbench.sim.kitchen_env.KitchenEnv`,
:class:`gdbench.sim.metaworld_env.MetaWorldTaskEnv`, the official LIBERO's env) subclasses :class:`TaskEnv`:
the runner restores a frozen trial without rendering, advances physics without building an
observation, observes only the cameras a policy reads, and renders views for recorders without
touching physics. Everything the runner reads is declared here, with its default where one family's
answer is everyone else's; nothing probes an env with ``getattr``.

:class:`TaskEnv` is also the one Gymnasium wrapper of every family: ``reset``, ``step`` and ``render``
are written once here, on top of the contract (``reset`` = :meth:`~TaskEnv.restore_trial` +
:meth:`~TaskEnv.observe`, ``step`` = :meth:`~TaskEnv.advance` + :meth:`~TaskEnv.observe`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

# (goal terms (predicate, subject, target, region), object facts): what TaskInfo.goal / .objects hold
Facts = tuple[tuple[tuple[str, str, str, str], ...], dict[str, dict[str, Any]]]


class TaskEnv(gym.Env[dict[str, Any], np.ndarray], ABC):
    """A task's env: frozen trials, the runner's fast path, and the Gymnasium API over them.

    A subclass sets the attributes without defaults (in its class or its ``__init__``) and
    implements the abstract methods; the rest have the defaults below.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 20}

    # ---- declared by every env
    action_space: spaces.Box
    observation_space: spaces.Dict
    noop_action: ClassVar[np.ndarray]  # the settle action (the arm held still, the gripper open)
    view_cameras: ClassVar[tuple[str, ...]]  # what videos and recordings show
    max_episode_steps: int  # settle steps + the task's step budget
    cameras: tuple[str, ...]  # what reset, step and observe() render (observe(cameras=...) narrows it)

    # ---- defaults
    depth: bool = False  # whether observations carry <camera>_depth
    # whether a policy that reads object poses gets them (the observation's ``privileged`` entry, or a
    # state vector that holds them)
    privileged: bool = False
    render_mode: str | None = None
    demo_orientation: ClassVar[str] = "raw"  # demo_frame's images: "raw" (robosuite's) or "rot180" (openpi's)
    _steps: int = 0  # control steps since the trial started (settle steps included)
    _init_hash: str = ""  # the state hash of the trial as given

    # ------------------------------------------------------------------ the runner's contract
    @abstractmethod
    def restore_trial(self, options: dict[str, Any] | None = None) -> dict[str, Any]:
        """Start from ``{"trial": i}`` (or ``{"state": s}``) without rendering; returns the ``info``."""

    @abstractmethod
    def advance(self, action: np.ndarray) -> tuple[float, bool, bool, dict[str, Any]]:
        """One control step and the goal check, no observation: (reward, terminated, truncated, info)."""

    @abstractmethod
    def observe(self, cameras: tuple[str, ...] | None = None) -> dict[str, Any]:
        """The observation, rendering only ``cameras`` (``()``: none; ``None``: :attr:`cameras`)."""

    @abstractmethod
    def render_views(self, cameras: tuple[str, ...], image_size: int | None = None,
                     depth: bool = False) -> dict[str, np.ndarray]:
        """``<camera>_image`` (and ``_depth``) renders for recorders; physics untouched."""

    @abstractmethod
    def eef_position(self) -> np.ndarray:
        """The end effector's world position (for recorders)."""

    @abstractmethod
    def state_hash(self) -> str:
        """Hash of the simulator's current full state (determinism checks, ``final_state_hash``)."""

    def will_observe(self, cameras: tuple[str, ...]) -> None:
        """The frames of ``cameras`` after the next restore or step will be read. An env that renders
        on :meth:`observe` (the default) ignores it; one whose frames are sampled inside the step (the
        official LIBERO's) renders them during that step only."""

    def task_facts(self) -> Facts | None:
        """The task's goal terms and object geometry as the env measured them in its own scene (the
        official LIBERO's, from the benchmark's BDDL and meshes), for privileged policies; ``None`` (the
        default) when the task spec describes them (gdbench's own scenes: ``TaskSpec.goal_terms`` and
        ``object_facts``)."""
        return None

    def perturbation_detail(self) -> dict[str, dict[str, Any]]:
        """What the scene perturbations did on the current trial, keyed by ``axis=level`` (JSON-safe);
        empty (the default) where none applies."""
        return {}

    @property
    def steps(self) -> int:
        """Control steps since the trial started (settle steps included)."""
        return self._steps

    @property
    def init_state_hash(self) -> str:
        """The state hash of the trial as given (a frozen trial's manifest hash)."""
        return self._init_hash

    # ------------------------------------------------------------------ the Gymnasium API, once for every family
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, Any], dict[str, Any]]:
        """``options``: ``{"trial": i}`` (frozen trial ``i``) or ``{"state": s}``; neither: a fresh scene
        drawn from the env's seeded generator (the official LIBERO: one of its init states)."""
        super().reset(seed=seed)
        self.will_observe(self.cameras)
        info = self.restore_trial(options)
        return self.observe(), info

    def step(self, action: np.ndarray) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        self.will_observe(self.cameras)
        reward, terminated, truncated, info = self.advance(action)
        return self.observe(), reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """The scene upright (``render_mode="rgb_array"``), else None."""
        if self.render_mode != "rgb_array":
            return None
        return self._upright_frame()

    @abstractmethod
    def _upright_frame(self) -> np.ndarray:
        """What :meth:`render` shows: the family's overview camera, upright (uint8, H x W x 3)."""

    def _set_render_mode(self, render_mode: str | None) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} is not supported; valid: "
                             f"{' or '.join(self.metadata['render_modes'])} or None")
        self.render_mode = render_mode
