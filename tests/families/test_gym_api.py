"""Every family's env passes Gymnasium's own checker through ``gymnasium.make`` (one Gymnasium wrapper,
:class:`gdbench.sim.contract.TaskEnv`, for all of them), and declares the whole env contract.

``check_env`` resets with and without seeds and options, steps with sampled actions, compares
seeded resets and steps for determinism, checks every observation against the observation space,
renders in ``rgb_array`` mode, and closes twice. Any warning it raises fails the test too, except
the two about unbounded ``Box`` limits: the state vectors (positions, joint angles) have none.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gdbench  # noqa: F401 - registers the ids
from gdbench.families import FAMILIES, load_suite
from gdbench.sim.contract import TaskEnv
from gdbench.suites.registration import env_id

UNBOUNDED = ("A Box observation space minimum value is -infinity", "A Box observation space maximum value is infinity")
# one task of every family; the official LIBERO's starts a worker in the benchmark's interpreter (.venv-libero)
# and resets it a dozen times: slow
ONE_PER_FAMILY = [
    pytest.param("libero_spatial", "on_stove", id="libero"),
    pytest.param("robocasa_h50", "OpenSingleDoor", id="robocasa"),
    pytest.param("metaworld_mt10", "reach", id="metaworld"),
    pytest.param("official_libero_spatial", None, id="official_libero", marks=pytest.mark.slow),
]


def test_one_task_of_every_family_is_checked() -> None:
    families = {load_suite(p.values[0]).family for p in ONE_PER_FAMILY}
    assert families == set(FAMILIES)


@pytest.mark.parametrize(("suite", "task"), ONE_PER_FAMILY)
def test_gymnasium_env_checker(suite: str, task: str | None) -> None:
    task = task or load_suite(suite).tasks[0].name  # the official suite: its first task
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make(env_id(suite, task), render_mode="rgb_array")
        try:
            raw = env.unwrapped
            assert isinstance(raw, TaskEnv)
            check_env(raw)
            frame = raw.render()
        finally:
            env.close()
    assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    unexpected = [str(w.message) for w in caught if not any(u in str(w.message) for u in UNBOUNDED)]
    assert not unexpected, unexpected


def test_an_env_missing_part_of_the_contract_cannot_be_built() -> None:
    """The contract's abstract methods are enforced: a family's env that leaves one out fails at once."""

    class Partial(TaskEnv):
        def restore_trial(self, options=None):
            return {}

    with pytest.raises(TypeError, match="abstract"):
        Partial()


def test_every_family_builds_a_task_env_declaring_what_the_runner_reads() -> None:
    """What the runner reads without a default (noop_action, view_cameras) is set by every family's env
    class, to its robot's values; what has a default (privileged, depth, ...) comes from TaskEnv."""
    for family in FAMILIES.values():
        cls = family.env_class
        assert isinstance(cls, type) and issubclass(cls, TaskEnv), family.name
        assert np.array_equal(cls.noop_action, np.array(family.robot.noop_action)), family.name
        assert tuple(cls.view_cameras) == family.robot.video_views, family.name
