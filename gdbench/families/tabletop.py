"""The LIBERO-style table-top family (``family = "libero"``): procedural robosuite scenes, the Panda."""

from __future__ import annotations

from typing import Any

import numpy as np

from gdbench.families.base import Family, Robot
from gdbench.sim.env import CAMERAS, GdbenchEnv
from gdbench.suites.spec import TabletopTask, TaskSpec
from gdbench.suites.tabletop import parse_tabletop_suite


def _sample(env: Any, task: TaskSpec, trial: int, seed: int) -> np.ndarray:
    return env.sample_state(np.random.default_rng(seed))


FAMILY = Family(
    name="libero",
    description="LIBERO-style table-top scenes (procedural objects and fixtures) with a fixed-base Panda",
    robot=Robot("Panda", GdbenchEnv.action_dim, GdbenchEnv.action_layout, GdbenchEnv.state_dim,
                tuple(GdbenchEnv.noop_action), CAMERAS, GdbenchEnv.view_cameras),
    conventions=("gdbench", "libero", "lerobot_libero"),
    parse=parse_tabletop_suite,
    env_class=GdbenchEnv,
    sample_state=_sample,
    task_type=TabletopTask,
    scripted_demos=True,
)
