"""Suite families: one record per family (:class:`Family`), and the suite recipe every caller shares.

``FAMILIES`` maps a family name (``[suite] family = "..."`` in a suite file) to its record. A new
family is a module with a ``FAMILY`` record and one line below. Everything else asks a record:

* :func:`load_suite` reads a suite file and lets its family parse the rest;
* :func:`family_of` is the record of a suite or task;
* :func:`open_task` / :func:`task_env` are "load suite -> load frozen states -> build env", once.

Inside the package the imports run one way: the family modules (:mod:`~gdbench.families.base` and one
per family) <- :mod:`~gdbench.families.registry` (the table) <- :mod:`~gdbench.families.init_states`
(frozen states, sampled by their family's record) <- this module; none of them imports this one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from gdbench.families.base import Family, Robot
from gdbench.families.init_states import load_task_states
from gdbench.families.registry import FAMILIES, family_of, get_family
from gdbench.sim.contract import TaskEnv
from gdbench.suites.reader import SuiteContext, available_suites, parse_head, read_suite_file
from gdbench.suites.spec import SuiteSpec, TaskSpec


def load_suite(name_or_path: str | Path, directory: Path | None = None) -> SuiteSpec:
    """Load a suite by name (``libero_spatial``) from the suites folder, or from a ``.toml`` path;
    every mistake in the file is reported with the file, task and field."""
    data, path = read_suite_file(name_or_path, directory)
    return parse_suite(data, path)


def parse_suite(data: dict[str, Any], path: Path) -> SuiteSpec:
    """Validate a parsed suite file (its TOML as a dict) and build its :class:`SuiteSpec`."""
    ctx = SuiteContext(path)
    head = parse_head(ctx, data, tuple(FAMILIES))
    return FAMILIES[head.family].parse(ctx, data, head)


def open_task(suite: str | SuiteSpec, task: str, suites_root: Path | str | None = None
              ) -> tuple[TaskSpec, np.ndarray]:
    """A task of a suite and its frozen init states (hash-checked)."""
    root = Path(suites_root) if suites_root else None
    spec = (suite if isinstance(suite, SuiteSpec) else load_suite(suite, root)).task(task)
    return spec, load_task_states(spec, root)


def task_env(suite: str | SuiteSpec, task: str, suites_root: Path | str | None = None, **kwargs: Any) -> TaskEnv:
    """The env of ``suite/task`` with its frozen init states (``kwargs`` go to the env: cameras, ...)."""
    spec, states = open_task(suite, task, suites_root)
    return family_of(spec).build_env(spec, init_states=states, **kwargs)


def build_env(task: TaskSpec, init_states: np.ndarray | None = None, **kwargs: Any) -> TaskEnv:
    """The env of a task of any family."""
    return family_of(task).build_env(task, init_states=init_states, **kwargs)


__all__ = ["FAMILIES", "Family", "Robot", "available_suites", "build_env", "family_of", "get_family",
           "load_suite", "load_task_states", "open_task", "parse_suite", "task_env"]
