"""Articulated fixtures (drawers on slide joints, a knob on a hinge) and the joint-state predicates."""

from __future__ import annotations

import re
import textwrap
import tomllib
from pathlib import Path

import mujoco
import numpy as np
import pytest

import gdbench.sim  # noqa: F401 - headless GL backend first
from gdbench.sim.env import GdbenchEnv
from gdbench.suites.errors import SuiteFileError
from gdbench.suites.spec import parse_suite

SUITE = textwrap.dedent('''
    [suite]
    name = "articulated_test"
    version = "1"
    max_steps = 100

    [fixtures]
    drawer_cabinet = { kind = "drawer_cabinet", pose = [0.12, 0.26, 0.0] }
    knob_stove = { kind = "knob_stove", pose = [0.0, -0.28, 0.0] }

    [[tasks]]
    name = "everything"
    instruction = "open the middle drawer, turn on the stove and put the bowl in the top drawer"
    goal = ["Open(drawer_cabinet.middle_drawer)", "TurnOn(knob_stove.knob)",
            "In(black_bowl, drawer_cabinet.top_drawer)"]
    [tasks.objects]
    black_bowl = { kind = "black_bowl", x = [-0.12, -0.1], y = [0.0, 0.02] }
''')


def _suite(text: str = SUITE):
    return parse_suite(tomllib.loads(text), Path("articulated_test.toml"))


@pytest.fixture(scope="module")
def env():
    task = _suite().tasks[0]
    e = GdbenchEnv(task, cameras=())
    e.reset(seed=3)
    yield e
    e.close()


def _set_joint(env: GdbenchEnv, key: str, value: float) -> None:
    d = env.scene.mj_data
    d.qpos[env.scene.part_qpos_adr[key]] = value
    mujoco.mj_forward(env.scene.mj_model, d)


NOOP = np.array([0, 0, 0, 0, 0, 0, -1.0])


def test_parts_are_in_the_model_and_stay_closed(env: GdbenchEnv) -> None:
    env.reset(seed=3)
    keys = set(env.scene.part_keys)
    assert keys == {"drawer_cabinet.top_drawer", "drawer_cabinet.middle_drawer", "drawer_cabinet.bottom_drawer",
                    "knob_stove.knob"}
    for _ in range(30):
        _, _, _, info = env.advance(NOOP)
    d = env.scene.mj_data
    for k in keys:
        assert abs(d.qpos[env.scene.part_qpos_adr[k]]) < 2e-3, k  # nothing drifts open under gravity
    assert info["subgoals"] == {"Open(drawer_cabinet.middle_drawer)": False, "TurnOn(knob_stove.knob)": False,
                                "In(black_bowl, drawer_cabinet.top_drawer)": False}
    priv = env.observe(())["privileged"]
    assert priv["drawer_cabinet.middle_drawer"].shape == (8,)
    assert env.observation_space["privileged"]["knob_stove.knob"].shape == (8,)


def test_open_close_and_turn_predicates_follow_the_joints(env: GdbenchEnv) -> None:
    env.reset(seed=3)
    _set_joint(env, "drawer_cabinet.middle_drawer", 0.15)
    truth = env._evaluate()
    assert truth["Open(drawer_cabinet.middle_drawer)"]
    _set_joint(env, "drawer_cabinet.middle_drawer", 0.10)  # 62% open: neither open nor closed
    assert not env._evaluate()["Open(drawer_cabinet.middle_drawer)"]
    _set_joint(env, "knob_stove.knob", 1.0)
    assert env._evaluate()["TurnOn(knob_stove.knob)"]
    _set_joint(env, "knob_stove.knob", 0.3)
    assert not env._evaluate()["TurnOn(knob_stove.knob)"]


def test_a_bowl_dropped_into_the_open_drawer_is_in_it(env: GdbenchEnv) -> None:
    env.reset(seed=3)
    scene = env.scene
    _set_joint(env, "drawer_cabinet.top_drawer", 0.16)
    pos, _ = scene.frame_poses()
    inside = pos[scene.frame_index["drawer_cabinet.top_drawer"]]
    d = scene.mj_data
    a = scene.free_qpos_adr["black_bowl"]
    d.qpos[a: a + 3] = inside + np.array([0.0, 0.0, 0.02])
    d.qpos[a + 3: a + 7] = [1, 0, 0, 0]
    mujoco.mj_forward(scene.mj_model, d)
    for _ in range(15):
        _, _, _, info = env.advance(NOOP)
    assert info["subgoals"]["In(black_bowl, drawer_cabinet.top_drawer)"], scene.object_poses()[0]
    # the drawer holds the bowl without being pushed shut (damping and friction loss keep it put)
    assert abs(d.qpos[scene.part_qpos_adr["drawer_cabinet.top_drawer"]] - 0.16) < 0.01


@pytest.mark.parametrize(("goal", "message"), [
    ('"Open(drawer_cabinet.nope)"', "has no moving part 'nope'"),
    ('"Open(black_bowl.rim)"', "has no moving part 'rim'"),
    ('"Open(drawer_cabinet, black_bowl)"', "takes one argument"),
    ('"On(drawer_cabinet.top_drawer)"', "takes two arguments"),
    ('"TurnOnn(knob_stove.knob)"', "did you mean 'TurnOn'"),
    ('"In(black_bowl, drawer_cabinet.top_drawr)"', "did you mean 'top_drawer'"),
])
def test_bad_joint_goals_are_reported(goal: str, message: str) -> None:
    text = re.sub(r"goal = \[.*?\]\n", f"goal = [{goal}]\n", SUITE, count=1, flags=re.DOTALL)
    assert text != SUITE
    with pytest.raises(SuiteFileError) as e:
        _suite(text)
    assert message in str(e.value) and "task 'everything'" in str(e.value) and "goal[0]" in str(e.value)
