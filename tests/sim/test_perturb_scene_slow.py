"""Scene perturbations across processes and families: the same trial is the same perturbed scene in
another process; a kitchen's shifted object stays in its region and its distractors on the counter;
Meta-World shifts its configuration and refuses the axes it does not define."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from gdbench.errors import SettingError
from gdbench.families import task_env
from gdbench.sim.predicates import TABLE

AXES = ["camera=medium", "distractors=one", "lighting=dim", "object_shift=small", "robot_init=small", "texture=table"]
PROBE = """
import json, sys
import gdbench.sim
from gdbench.families import task_env
env = task_env(sys.argv[1], sys.argv[2], cameras=(), perturbations=json.loads(sys.argv[3]))
out = {}
for trial in (0, 3):
    env.restore_trial({"trial": trial})
    cam = env.scene.mj_model.camera(env.perturbed_cameras[0]).id
    out[trial] = [env.state_hash(), env.perturbation_detail(), env.scene.mj_data.cam_xpos[cam].tolist()]
print(json.dumps(out))
env.close()
"""


def _probe(suite: str, task: str) -> dict:
    r = subprocess.run([sys.executable, "-c", PROBE, suite, task, json.dumps(AXES)], capture_output=True, text=True,
                       check=True, timeout=300)
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize(("suite", "task"), [("libero_spatial", "next_to_plate"), ("robocasa_h50", "PnPCounterToCab")])
def test_a_perturbed_trial_is_the_same_scene_in_another_process(suite: str, task: str) -> None:
    there = _probe(suite, task)
    env = task_env(suite, task, cameras=(), perturbations=AXES)
    try:
        for trial in (0, 3):
            env.restore_trial({"trial": trial})
            cam = env.scene.mj_model.camera(env.perturbed_cameras[0]).id
            here = [env.state_hash(), env.perturbation_detail(), env.scene.mj_data.cam_xpos[cam].tolist()]
            assert json.loads(json.dumps(here)) == there[str(trial)], (suite, task, trial)
        assert there["0"][0] != there["3"][0]
        if suite == "robocasa_h50":
            _check_kitchen(env)
    finally:
        env.close()


def _check_kitchen(env) -> None:
    scene = env.scene
    for trial in (1, 12):
        info = env.restore_trial({"trial": trial})
        assert not info["success"]
        detail = env.perturbation_detail()
        (name,) = detail["object_shift=small"]["objects"]
        assert name.startswith("obj__")
        placed = detail["distractors=one"]["objects"]["distractor_0"]
        assert placed["position"] is not None, placed
        i = scene.object_index["distractor_0"]
        touching = {b if a == i else a for a, b in scene.contact_pairs() if i in (a, b)}
        assert touching <= {TABLE}
        gap = np.linalg.norm(np.array(placed["position"]) - scene.frame_poses()[0][scene.object_index[name]][:2])
        assert gap > 0.08


def test_metaworld_shifts_its_configuration_and_refuses_distractors() -> None:
    with pytest.raises(SettingError, match="distractors"):
        task_env("metaworld_mt10", "push", perturbations=["distractors=one"])
    env = task_env("metaworld_mt10", "push", perturbations=["object_shift=medium", "robot_init=small", "camera=small"])
    clean = task_env("metaworld_mt10", "push")
    try:
        for trial in (0, 2):
            info = env.restore_trial({"trial": trial})
            assert info["init_state_hash"] == clean.restore_trial({"trial": trial})["init_state_hash"]
            d = env.perturbation_detail()
            moved = np.array(d["object_shift=medium"]["object"]["offset_m"])
            assert np.linalg.norm(moved) == pytest.approx(0.06 * 0.75, abs=1e-3)  # Meta-World's scale
            obj = env.observe(cameras=())["state"][4:6]
            np.testing.assert_allclose(obj - clean.observe(cameras=())["state"][4:6], moved, atol=0.01)
            assert np.linalg.norm(d["robot_init=small"]["hand_offset_m"]) > 0
    finally:
        env.close()
        clean.close()


def test_distractors_keep_clear_of_the_door_a_goal_works() -> None:
    """CloseSingleDoor: the cabinet's door sweeps the counter in front of it, so no distractor stands
    there (three distractors used to land in that patch and block the door)."""
    import math

    from gdbench.sim import perturb as pt
    from gdbench.sim.placement import footprint

    env = task_env("robocasa_h50", "CloseSingleDoor", cameras=(), perturbations=["distractors=three"])
    try:
        cab = env.task.object("cab")
        zone = pt.sweep_zone(footprint(cab.model(), *cab.fixed_pose))
        c, s = math.cos(zone.yaw), math.sin(zone.yaw)
        placed = 0
        for trial in range(4):
            env.restore_trial({"trial": trial})
            for d in env.perturbation_detail()["distractors=three"]["objects"].values():
                if d["position"] is None:
                    continue
                placed += 1
                dx, dy = d["position"][0] - zone.cx, d["position"][1] - zone.cy
                lx, ly = c * dx + s * dy, -s * dx + c * dy
                assert abs(lx) > zone.hx or abs(ly) > zone.hy, (trial, d)
        assert placed >= 10  # the zone leaves room: nearly every distractor still finds a spot
    finally:
        env.close()
