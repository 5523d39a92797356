"""The suite-family records: every suite file maps to a registered family, each family's record
builds its tasks' envs and trials, and one real episode per family runs through the records."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from gdbench.errors import UnknownNameError
from gdbench.families import FAMILIES, family_of, get_family, load_suite, open_task
from gdbench.families.init_states import states_dir
from gdbench.paths import suites_dir
from gdbench.policies.registry import load_card, make_policy
from gdbench.protocol.episode import run_episode, task_info
from gdbench.seeding import trial_seed
from gdbench.sim.contract import TaskEnv

SUITE_FILES = sorted(suites_dir().glob("*.toml"))
# one task per family, run for one episode by its own expert (the official LIBERO's by the random
# policy until it has an expert: the episode must run to its budget and fail)
ONE_PER_FAMILY = {"libero": ("libero_spatial", "on_stove", "scripted"),
                  "robocasa": ("robocasa_h50", "OpenSingleDoor", "scripted"),
                  "metaworld": ("metaworld_mt10", "reach", "metaworld-expert"),
                  "official_libero": ("official_libero_object", "pick_up_the_milk_and_place_it_in_the_basket",
                                      "random")}


SHIPPED = {"libero_spatial": 10, "libero_object": 10, "libero_goal": 10, "libero_long": 10, "robocasa_h50": 24,
           "metaworld_mt10": 10, "metaworld_mt50": 50, "official_libero_90": 90,
           **{f"official_libero_{b}{k}": 10 for b in ("spatial", "object", "goal", "10")
              for k in ("", "_lan", "_object", "_swap", "_task")}}


def test_the_shipped_suites_and_their_frozen_trials_exist() -> None:
    """Tests built from the suite files would vanish with a missing file: this one fails instead."""
    assert {p.stem for p in SUITE_FILES} >= set(SHIPPED), f"suite files missing from {suites_dir()}"
    for name, n_tasks in SHIPPED.items():
        suite = load_suite(name)
        assert len(suite.tasks) == n_tasks, name
        manifest = states_dir(name).parent / f"{name}.json"
        assert manifest.is_file(), manifest
        if not family_of(suite).stores_states:  # the official benchmark ships its states; the manifest has their hashes
            assert set(json.loads(manifest.read_text())["tasks"]) == set(suite.task_names), name
            continue
        for t in suite.tasks:
            assert (states_dir(name) / f"{t.name}.npz").is_file(), (name, t.name)


def test_every_suite_file_names_a_registered_family() -> None:
    assert SUITE_FILES, f"no suite files in {suites_dir()}"
    for path in SUITE_FILES:
        family = tomllib.loads(path.read_text())["suite"].get("family", "libero")
        assert family in FAMILIES, (path.name, family)
        suite = load_suite(path.stem)
        assert all(isinstance(t, FAMILIES[family].task_type) for t in suite.tasks)


def test_every_family_is_exercised_here() -> None:
    assert set(ONE_PER_FAMILY) == set(FAMILIES)


def test_unknown_family_names_the_choices() -> None:
    with pytest.raises(UnknownNameError, match="unknown suite family .libero_pro.*libero, metaworld, official_libero, robocasa"):
        get_family("libero_pro")


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_robot_record_matches_the_env(family: str) -> None:
    record = FAMILIES[family]
    suite_name, task_name, _ = ONE_PER_FAMILY[family]
    task, states = open_task(suite_name, task_name)
    assert family_of(task) is record
    env = record.build_env(task, init_states=states, cameras=())
    try:
        assert isinstance(env, TaskEnv)
        assert env.action_space.shape == (record.robot.action_dim,)
        assert np.array_equal(env.noop_action, np.array(record.robot.noop_action))
        assert tuple(env.view_cameras) == record.robot.video_views
        env.restore_trial({"trial": 0})
        obs = env.observe(cameras=())
        assert obs["state"].shape == (record.robot.state_dim,)
    finally:
        env.close()
    info = task_info(task, seed=0, trial=0)
    assert (info.family, info.action_dim) == (family, record.robot.action_dim)


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_one_episode_per_family(family: str) -> None:
    """A real episode of each family through its record: the expert solves trial 0."""
    suite_name, task_name, card = ONE_PER_FAMILY[family]
    task, states = open_task(suite_name, task_name)
    policy = make_policy(load_card(card))
    env = family_of(task).build_env(task, init_states=states, cameras=policy.requirements.cameras, privileged=True)
    try:
        result = run_episode(env, policy, task, 0, card, 0, trial_seed(suite_name, task_name, 0))
    finally:
        env.close()
        policy.close()
    assert result.error is None, result.error
    if card == "random":
        assert not result.success and result.steps == task.max_steps + task.settle_steps
    else:
        assert result.success and 0 < result.steps < task.max_steps + task.settle_steps
    assert result.init_state_hash and result.final_state_hash


def test_kitchen_trial_resolves_once_through_the_record() -> None:
    task, _ = open_task("robocasa_h50", "PnPCounterToCab")
    record = family_of(task)
    concrete = record.resolve(task, 13)
    assert concrete.kitchen is task.scenes[1].kitchen  # trial 13 is in the 2nd kitchen
    assert task_info(task, trial=13).instruction == concrete.instruction
