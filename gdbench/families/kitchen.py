"""The RoboCasa-style kitchen family (``family = "robocasa"``): procedural kitchens, the mobile PandaOmron."""

from __future__ import annotations

from typing import Any

import numpy as np

from gdbench.families.base import Family, Robot
from gdbench.sim.kitchen_env import KitchenEnv
from gdbench.suites.kitchen import KitchenTask, parse_kitchen_suite
from gdbench.suites.spec import TaskSpec


def _sample(env: Any, task: TaskSpec, trial: int, seed: int) -> np.ndarray:
    return env.sample_state(np.random.default_rng(seed), trial=trial)  # each trial in its kitchen scene


FAMILY = Family(
    name="robocasa",
    description="RoboCasa-style kitchens (counter runs, articulated appliances, five kitchens) with the "
                "mobile PandaOmron",
    robot=Robot("PandaOmron", KitchenEnv.action_dim, KitchenEnv.action_layout, KitchenEnv.state_dim,
                tuple(KitchenEnv.noop_action), KitchenEnv.available_cameras, KitchenEnv.view_cameras),
    conventions=("gdbench", "robocasa"),
    parse=parse_kitchen_suite,
    env_class=KitchenEnv,
    sample_state=_sample,
    task_type=KitchenTask,
)
