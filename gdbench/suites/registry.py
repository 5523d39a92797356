"""Gymnasium registration: ``gdbench/<suite>-<task>-v0`` for every task of every suite file.

``gymnasium.make("gdbench/libero_spatial-on_stove-v0")`` works after :func:`register_envs`
(also run by Gymnasium itself through the ``gymnasium.envs`` plugin entry point). Keyword
arguments of ``make`` go to the env (``cameras``, ``image_size``, ``depth``, ``privileged``,
``render_mode``): :class:`gdbench.sim.env.GdbenchEnv`, for a kitchen suite
:class:`gdbench.sim.kitchen_env.KitchenEnv`, or for a Meta-World suite
:class:`gdbench.suites.metaworld.MetaWorldTaskEnv`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym

from gdbench.suites.spec import TaskSpec, available_suites, load_suite


def build_env(task: TaskSpec, init_states: Any = None, **kwargs: Any):
    """The env of a task of any family: :class:`gdbench.sim.env.GdbenchEnv` for the LIBERO-style
    suites, :class:`gdbench.suites.metaworld.MetaWorldTaskEnv` for Meta-World."""
    if task.family == "metaworld":
        from gdbench.suites.metaworld import MetaWorldTaskEnv

        return MetaWorldTaskEnv(task, init_states=init_states, **kwargs)
    if task.family == "robocasa":
        from gdbench.sim.kitchen_env import KitchenEnv

        return KitchenEnv(task, init_states=init_states, **kwargs)
    from gdbench.sim.env import GdbenchEnv

    return GdbenchEnv(task, init_states=init_states, **kwargs)


def family_limits(family: str) -> tuple[tuple[str, ...], int, int]:
    """(cameras, state size, action size) of a suite family's robot."""
    if family == "metaworld":
        from gdbench.suites import metaworld

        return metaworld.CAMERAS, metaworld.STATE_DIM, metaworld.ACTION_DIM
    if family == "robocasa":
        from gdbench.sim.kitchen_env import KitchenEnv

        return KitchenEnv.available_cameras, KitchenEnv.state_dim, KitchenEnv.action_dim
    from gdbench.sim.env import CAMERAS

    return CAMERAS, 8, 7


def make_env(suite: str, task: str, suites_root: str | None = None, **kwargs: Any):
    """Build the env of ``suite/task`` with its frozen init states."""
    from gdbench.suites.init_states import load_task_states

    root = Path(suites_root) if suites_root else None
    spec = load_suite(suite, root).task(task)
    return build_env(spec, init_states=load_task_states(spec, root), **kwargs)


def register_envs(suites_root: Path | None = None) -> list[str]:
    """Register every task's env id; returns the ids."""
    ids = []
    for name in available_suites(suites_root):
        suite = load_suite(name, suites_root)
        for t in suite.tasks:
            if t.env_id not in gym.registry:
                gym.register(
                    id=t.env_id,
                    entry_point="gdbench.suites.registry:make_env",
                    kwargs={"suite": name, "task": t.name,
                            "suites_root": str(suites_root) if suites_root else None},
                    disable_env_checker=False,
                )
            ids.append(t.env_id)
    return ids
