"""Gymnasium registration: ``gdbench/<suite>-<task>-v0`` for every task of every suite file.

``gymnasium.make("gdbench/libero_spatial-on_stove-v0")`` works after :func:`register_envs`.
Keyword arguments of ``make`` go to the task's env, which its family's record builds (``cameras``,
``image_size``, ``depth``, ``privileged``, ``render_mode``): :class:`gdbench.sim.env.GdbenchEnv`,
:class:`gdbench.sim.kitchen_env.KitchenEnv` or :class:`gdbench.sim.metaworld_env.MetaWorldTaskEnv`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym

from gdbench.families import available_suites, load_suite, task_env
from gdbench.sim.contract import TaskEnv


def make_env(suite: str, task: str, suites_root: str | None = None, **kwargs: Any) -> TaskEnv:
    """Build the env of ``suite/task`` with its frozen init states (Gymnasium's entry point)."""
    return task_env(suite, task, suites_root, **kwargs)


def register_envs(suites_root: Path | None = None) -> list[str]:
    """Register every task's env id; returns the ids."""
    ids = []
    for name in available_suites(suites_root):
        suite = load_suite(name, suites_root)
        for t in suite.tasks:
            if t.env_id not in gym.registry:
                gym.register(
                    id=t.env_id,
                    entry_point="gdbench.families.gym:make_env",
                    kwargs={"suite": name, "task": t.name,
                            "suites_root": str(suites_root) if suites_root else None},
                    disable_env_checker=False,
                )
            ids.append(t.env_id)
    return ids
