"""Gymnasium registration: ``gdbench/<suite>-<task>-v0`` for every task of every suite file.

``gymnasium.make("gdbench/libero_spatial-on_stove-v0")`` works after ``import gdbench``, which
registers the installed suites' ids (:mod:`gdbench.suites.registration`, reading names only);
:func:`register_envs` registers a folder of your own suite files.
Keyword arguments of ``make`` go to the task's env, which its family's record builds (``cameras``,
``image_size``, ``depth``, ``privileged``, ``render_mode``): :class:`gdbench.sim.env.GdbenchEnv`,
:class:`gdbench.sim.kitchen_env.KitchenEnv`, :class:`gdbench.sim.metaworld_env.MetaWorldTaskEnv` or the
official LIBERO's env. Each is a :class:`gdbench.sim.contract.TaskEnv`, whose ``reset``, ``step`` and
``render`` (written once there, for every family) are the Gymnasium API over the runner's contract.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from gdbench.families import task_env
from gdbench.sim.contract import TaskEnv
from gdbench.suites.registration import register_envs as _register


def make_env(suite: str, task: str, suites_root: str | None = None, **kwargs: Any) -> TaskEnv:
    """Build the env of ``suite/task`` with its frozen init states (Gymnasium's entry point)."""
    return task_env(suite, task, suites_root, **kwargs)


def register_envs(suites_root: Path | None = None) -> list[str]:
    """Register every task's env id; returns the ids (``import gdbench`` already registered the
    installed suites; call this for a folder of your own)."""
    return _register(suites_root)
