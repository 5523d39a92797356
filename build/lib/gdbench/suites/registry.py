"""Gymnasium registration: ``gdbench/<suite>-<task>-v0`` for every task of every suite file.

``gymnasium.make("gdbench/libero_spatial-on_stove-v0")`` works after :func:`register_envs`
(also run by Gymnasium itself through the ``gymnasium.envs`` plugin entry point). Keyword
arguments of ``make`` go to :class:`gdbench.sim.env.GdbenchEnv` (``cameras``, ``image_size``,
``depth``, ``privileged``, ``render_mode``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym

from gdbench.suites.spec import available_suites, load_suite


def make_env(suite: str, task: str, suites_root: str | None = None, **kwargs: Any):
    """Build the env of ``suite/task`` with its frozen init states."""
    from gdbench.sim.env import GdbenchEnv
    from gdbench.suites.init_states import load_task_states

    root = Path(suites_root) if suites_root else None
    spec = load_suite(suite, root).task(task)
    return GdbenchEnv(spec, init_states=load_task_states(spec, root), **kwargs)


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
