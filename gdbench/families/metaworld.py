"""The Meta-World family (``family = "metaworld"``): the ``metaworld`` package's v3 tasks, the Sawyer."""

from __future__ import annotations

from typing import Any

import numpy as np

from gdbench.families.base import Family, Robot
from gdbench.sim import metaworld_env as mw
from gdbench.suites.metaworld import MetaWorldTask, parse_metaworld_suite
from gdbench.suites.reader import SuiteContext
from gdbench.suites.spec import SuiteSpec, TaskSpec


def _parse(ctx: SuiteContext, data: dict[str, Any], head: SuiteSpec) -> SuiteSpec:
    return parse_metaworld_suite(ctx, data, head, mw.env_names)


def _sampling_env(task: TaskSpec) -> Any:
    assert isinstance(task, MetaWorldTask)
    return mw.env_class(task.env)()  # the package's own env: its task sampling draws the trial


def _sample(env: Any, task: TaskSpec, trial: int, seed: int) -> np.ndarray:
    assert isinstance(task, MetaWorldTask)
    return mw.sample_rand_vec(task.env, seed, env)


FAMILY = Family(
    name="metaworld",
    description="Meta-World v3 (the metaworld package's Sawyer tasks, goal observable); trials freeze the "
                "package's configuration vector",
    robot=Robot("Sawyer", mw.ACTION_DIM, "dx dy dz, gripper", mw.STATE_DIM, tuple(mw.NOOP), mw.CAMERAS,
                mw.VIEW_CAMERAS, control_hz=80.0),  # the package's frame skip 5 at 2.5 ms
    conventions=("gdbench", "lerobot_metaworld"),
    parse=_parse,
    env_class=mw.MetaWorldTaskEnv,
    sample_state=_sample,
    task_type=MetaWorldTask,
    sampling_env=_sampling_env,
    scripted_demos=True,  # by the package's own scripted policies, as LeRobot's Meta-World env shows them
    demo_layout="metaworld",
)
