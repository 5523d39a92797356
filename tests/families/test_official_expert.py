"""The scripted expert on the official LIBERO: the scene facts the benchmark's worker measures, and
whole episodes through ``gdbench run`` (real benchmark subprocesses, real files)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from gdbench.families import open_task
from gdbench.official.client import OfficialLiberoEnv
from gdbench.policies.expert import with_drawers_opened

SPATIAL = "official_libero_spatial"
BOWL_TASK = "pick_up_the_black_bowl_between_the_plate_and_the_ramekin_and_place_it_on_the_plate"
GOAL = "official_libero_goal"
DRAWER_TASK = "open_the_top_drawer_and_put_the_bowl_inside"


def facts_after(suite: str, task_name: str, trial: int) -> tuple:
    task, hashes = open_task(suite, task_name)
    env = OfficialLiberoEnv(task, init_states=hashes, cameras=(), privileged=True)
    try:
        env.restore_trial({"trial": trial})
        goal, objects = env.task_facts()
        return goal, objects, env.observe(())["privileged"]
    finally:
        env.close()


def test_the_goal_and_the_geometry_come_from_the_benchmarks_bddl_and_meshes() -> None:
    goal, objects, priv = facts_after(SPATIAL, BOWL_TASK, 3)
    assert goal == (("On", "akita_black_bowl_1", "plate_1", "top"),)
    bowl, plate = objects["akita_black_bowl_1"], objects["plate_1"]
    assert bowl["grasp"]["kind"] == "rim" and 0.03 < bowl["grasp"]["radius"] < bowl["radius"] < 0.07
    assert plate["grasp"] is None  # wider than the hand and not hollow: pushed, never grasped
    assert objects["wooden_cabinet_1"]["fixture"] and set(objects["wooden_cabinet_1"]["parts"]) == {
        "top_region", "middle_region", "bottom_region"}
    # poses of upright frames (w x y z), and the drawers' joint positions
    assert priv["akita_black_bowl_1"].shape == (7,) and priv["wooden_cabinet_1.top_region"].shape == (8,)
    # the same facts whichever trial the worker restored first (the geometry is the model's, not a state's)
    assert json.dumps(facts_after(SPATIAL, BOWL_TASK, 0)[:2], sort_keys=True) == json.dumps((goal, objects),
                                                                                             sort_keys=True)


def expert_episode(suite: str, task_name: str, trial: int) -> Any:
    """The scripted expert's episode of one official trial (privileged, no camera)."""
    from gdbench.policies.expert import ScriptedExpert
    from gdbench.protocol.episode import run_episode

    task, hashes = open_task(suite, task_name)
    env = OfficialLiberoEnv(task, init_states=hashes, cameras=(), privileged=True)
    try:
        return run_episode(env, ScriptedExpert(), task, trial, "scripted")
    finally:
        env.close()


def test_a_drawer_is_opened_before_something_is_put_in_it() -> None:
    goal, objects, priv = facts_after(GOAL, DRAWER_TASK, 0)
    assert goal == (("In", "akita_black_bowl_1", "wooden_cabinet_1", "top_region"),)  # the BDDL says only that
    drawer = objects["wooden_cabinet_1"]["parts"]["top_region"]
    assert drawer["joint"] == "slide" and drawer["regions"]["inside"]["half"][2] > 0
    assert with_drawers_opened(goal, objects, priv) == (("Open", "wooden_cabinet_1", "", "top_region"), *goal)
    opened = {**priv, "wooden_cabinet_1.top_region": np.r_[priv["wooden_cabinet_1.top_region"][:7], drawer["opened"]]}
    assert with_drawers_opened(goal, objects, opened) == goal  # an open drawer is not opened again


def test_the_expert_solves_official_trials_through_gdbench_run(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "gdbench.cli", "run", "--suite", SPATIAL, "--task", BOWL_TASK,
                        "--policy", "scripted", "--trials", "2", "--workers", "1", "--video", "all", "--video-max",
                        "1", "--out", str(tmp_path)],
                       check=False, capture_output=True, text=True, timeout=900, env=dict(os.environ))
    assert r.returncode == 0, r.stderr[-3000:]
    run_dir = next((tmp_path / "runs").iterdir())
    records = [json.loads(line) for line in (run_dir / "episodes.jsonl").read_text().splitlines()]
    assert [(e["trial"], e["error"], e["success"]) for e in records] == [(0, None, True), (1, None, True)]
    assert all(e["steps"] < 10 + 220 for e in records)  # within openpi's budget for the Spatial suite
    assert "no recording" not in r.stderr, r.stderr[-2000:]
    videos = sorted((run_dir / "videos").rglob("*.mp4"))
    assert [v.name for v in videos] == ["trial_000_success.mp4"]  # videos record on the official scenes too


def test_the_expert_pushes_the_goal_plate_from_inside_its_rim() -> None:
    """The Goal suite's plate stands before the cabinet, nearer than the hand is wide: the push sets
    up inside the plate's rim (it found no way down behind it before: 0/50)."""
    result = expert_episode(GOAL, "push_the_plate_to_the_front_of_the_stove", 0)
    assert result.error is None and result.success, (result.error, result.steps)


def test_an_objects_facts_do_not_depend_on_the_scene_it_is_measured_in() -> None:
    """Before any trial is restored the worker holds the constructor's placement, where something
    stands over the Goal suite's bowl: the bowl is still found hollow (its own floor under the ray),
    so it is pinched by the rim, not pushed."""
    task, hashes = open_task(GOAL, DRAWER_TASK)
    env = OfficialLiberoEnv(task, init_states=hashes, cameras=(), privileged=True)
    try:
        _, objects = env.task_facts()
    finally:
        env.close()
    assert objects["akita_black_bowl_1"]["grasp"]["kind"] == "rim"
    assert objects["plate_1"]["grasp"] is None  # a plate is still pushed


LONG = "official_libero_10"
BOTTOM_DRAWER_TASK = "kitchen_scene4_put_the_black_bowl_in_the_bottom_drawer_of_the_cabinet_and_close_it"


def test_a_fixture_is_closed_after_what_goes_into_it() -> None:
    from gdbench.policies.expert import closing_last

    goal, _, _ = facts_after(LONG, BOTTOM_DRAWER_TASK, 0)
    # the BDDL lists the Close first; closed first, the drawer holds nothing and the bowl cannot go in
    assert goal[0][0] == "Close" and closing_last(goal) == (goal[1], goal[0])
    kept = (("In", "a", "b", "r"), ("Close", "b", "", "d"), ("On", "x", "y", "top"))
    assert closing_last(kept) == kept


def test_a_low_drawer_under_another_is_filled_and_pushed_shut_level() -> None:
    """The LIBERO-10 bottom drawer (open at the start, two drawers above it): the bowl taken by the rim
    across the slide (the hand clear of the drawer fronts above), set down in front of the carcass,
    and the drawer pushed shut by the hand pointing in and down (pushed from above, the hand met the
    middle drawer's handle and the forearm the carcass, 6 cm short of shut: 0/50 before)."""
    result = expert_episode(LONG, BOTTOM_DRAWER_TASK, 3)
    assert result.error is None and result.success, (result.error, result.steps, result.subgoals)


def test_drawer_fronts_below_the_pinch_or_around_the_subject_are_not_in_the_way() -> None:
    """Spatial's bowl in the pulled-out top drawer: the closed drawers' fronts under it and its own
    drawer's front leave its rim side as it was (counted as obstacles, they sent the hand to a side
    it could not take the bowl from: trial 9 failed)."""
    result = expert_episode(SPATIAL, "pick_up_the_black_bowl_in_the_top_drawer_of_the_wooden_cabinet_and_place_it_"
                                     "on_the_plate", 9)
    assert result.error is None and result.success, (result.error, result.steps)
