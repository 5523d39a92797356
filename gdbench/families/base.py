"""The suite-family record: everything family-specific about a suite, in one declared place.

A :class:`Family` says how its part of a suite file is read (``parse``), what its tasks' envs are
(``env_class``), how its frozen trials are sampled (``sample_states``), which robot its envs drive
(:class:`Robot`: action and state sizes, no-op action, cameras, video views), which observation
conventions it can serve, and whether the scripted expert can record demonstrations on it.
Everything that used to switch on a family's name asks its record instead; a new family is one
module with a ``FAMILY`` record and one line in :mod:`gdbench.families`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from gdbench.seeding import trial_seed
from gdbench.sim.contract import TaskEnv
from gdbench.suites.reader import SuiteContext
from gdbench.suites.spec import SuiteSpec, TaskSpec


@dataclass(frozen=True)
class Robot:
    """The robot a family's envs drive, as the runner and policies see it."""

    name: str
    action_dim: int
    action_layout: str
    state_dim: int
    noop_action: tuple[float, ...]  # the settle action
    cameras: tuple[str, ...]  # what a policy may ask to have rendered
    video_views: tuple[str, ...]  # what videos and recordings show
    image_size: int | None = None  # the one render size its suites' protocol fixes (None: whatever a policy asks)
    control_hz: float = 20.0  # control steps per second (what a modelled latency is counted in)

    def __post_init__(self) -> None:
        if len(self.noop_action) != self.action_dim:
            raise ValueError(f"{self.name}: a no-op action of {len(self.noop_action)} values for a "
                             f"{self.action_dim}-D action")
        absent = [c for c in self.video_views if c not in self.cameras]
        if absent:
            raise ValueError(f"{self.name}: video views {absent} are not cameras of the robot")

    def hold_action(self, last: np.ndarray | None) -> np.ndarray:
        """The action that keeps the robot still with the gripper as ``last`` commanded it (the no-op's
        gripper before any action): the robot's last action value is its gripper."""
        hold = np.array(self.noop_action, dtype=np.float64)
        if last is not None:
            hold[-1] = float(last[-1])
        return hold


@dataclass(frozen=True)
class Family:
    """One suite family (see the module docstring)."""

    name: str  # what suite files say in ``[suite] family = "..."``
    description: str
    robot: Robot
    conventions: tuple[str, ...]  # observation conventions its robot can serve
    parse: Callable[[SuiteContext, dict[str, Any], SuiteSpec], SuiteSpec]
    env_class: Callable[..., TaskEnv]  # (task, init_states=None, cameras=..., image_size=..., depth=..., ...)
    # trial ``trial``'s frozen state drawn from ``seed``: (sampling env, task, trial, seed) -> state
    sample_state: Callable[[Any, TaskSpec, int, int], np.ndarray]
    task_type: type[TaskSpec] = TaskSpec
    scripted_demos: bool = False  # a scripted expert can record demonstrations on its scenes
    # how its demos are recorded and exported (gdbench.demos): "libero" (gdbench's expert, robomimic/LIBERO
    # HDF5, LeRobot's LIBERO features) or "metaworld" (the package's scripted policies, LeRobot's Meta-World
    # features)
    demo_layout: str = "libero"
    # a task's env for sampling frozen trials (no cameras); ``None``: ``env_class(task, cameras=())``
    sampling_env: Callable[[TaskSpec], Any] | None = None
    # whether the frozen states are stored (``<suite>/<task>.npz``); False: an external benchmark ships
    # them and the manifest keeps only their hashes, which its env checks when it restores a trial
    stores_states: bool = True
    # the versions of the interpreter a family's envs run in, when it is not gdbench's own (recorded in
    # run.json under versions.benchmark; asking also checks that the interpreter is there)
    external_versions: Callable[[], dict[str, str]] | None = None

    def build_env(self, task: TaskSpec, init_states: np.ndarray | None = None, **kwargs: Any) -> TaskEnv:
        """The env of ``task`` (built once per task; trials are restored, never rebuilt)."""
        self.check_task(task)
        return self.env_class(task, init_states=init_states, **kwargs)

    def check_task(self, task: TaskSpec) -> None:
        if not isinstance(task, self.task_type):
            raise TypeError(f"the {self.name} family builds {self.task_type.__name__}s, not {type(task).__name__} "
                            f"({task.suite}/{task.name})")

    def resolve(self, task: TaskSpec, trial: int) -> TaskSpec:
        """The concrete task trial ``trial`` runs (a kitchen task's scene and object kinds), worked out here once."""
        return task.for_trial(trial)

    def sample_states(self, task: TaskSpec) -> tuple[np.ndarray, np.ndarray]:
        """The ``task.trials`` frozen states, trial ``i`` drawn with :func:`trial_seed` ``(suite, task, i)``,
        and those seeds."""
        self.check_task(task)
        seeds = np.array([trial_seed(task.suite, task.name, i) for i in range(task.trials)], dtype=np.uint64)
        env = self.sampling_env(task) if self.sampling_env else self.env_class(task, cameras=())
        try:
            states = np.stack([self.sample_state(env, task, i, int(s))
                               for i, s in enumerate(seeds)])
        finally:
            env.close()
        return states, seeds
