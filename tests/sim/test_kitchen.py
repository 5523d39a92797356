"""RoboCasa-style kitchens: the suite file, KitchenEnv on real PandaOmron scenes, push buttons, the
RoboCasa thresholds, the robocasa convention, determinism across processes, a run and Table 2."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

import gdbench.sim  # noqa: F401 - selects the headless GL backend before MuJoCo loads
from gdbench.errors import SuiteFileError
from gdbench.families import load_suite
from gdbench.families.gym import make_env
from gdbench.families.init_states import manifest_path
from gdbench.paths import REPO_DIR, suites_dir
from gdbench.policies.conventions import get_convention

SUITE = "robocasa_h50"
CAMS = ("robot0_agentview_left", "robot0_agentview_right", "robot0_eye_in_hand")
# docs/protocols.md section 3: RoboCasa's 24 atomic tasks of the Human-50 setting, groups and step budgets
PROTOCOL = {
    "Pick&Place": {"PnPCounterToCab": 500, "PnPCabToCounter": 500, "PnPCounterToSink": 700, "PnPSinkToCounter": 500,
                   "PnPCounterToMicrowave": 600, "PnPMicrowaveToCounter": 500, "PnPCounterToStove": 500,
                   "PnPStoveToCounter": 500},
    "Doors/Drawers": {"OpenSingleDoor": 500, "CloseSingleDoor": 500, "OpenDoubleDoor": 1000, "CloseDoubleDoor": 700,
                      "OpenDrawer": 500, "CloseDrawer": 500},
    "Others": {"TurnOnSinkFaucet": 500, "TurnOffSinkFaucet": 500, "TurnSinkSpout": 500, "TurnOnStove": 500,
               "TurnOffStove": 500, "CoffeeSetupMug": 600, "CoffeeServeMug": 600, "CoffeePressButton": 300,
               "TurnOnMicrowave": 500, "TurnOffMicrowave": 500},
}


def test_the_suite_is_robocasas_protocol() -> None:
    suite = load_suite(SUITE)
    assert suite.family == "robocasa"
    assert suite.groups == ("Pick&Place", "Doors/Drawers", "Others")
    got = {g: {t.name: t.max_steps for t in suite.tasks if t.group == g} for g in suite.groups}
    assert got == PROTOCOL
    assert all(t.trials == 50 for t in suite.tasks)
    names = [s.kitchen.scene for s in suite.tasks[0].scenes]
    assert names == ["layout1_style1", "layout2_style2", "layout4_style4", "layout6_style9", "layout7_style10"]


def test_trials_are_split_over_the_five_kitchens() -> None:
    task = load_suite(SUITE).task("PnPCounterToSink")
    assert [task.scene_of(i) for i in (0, 9, 10, 19, 20, 39, 40, 49)] == [0, 0, 1, 1, 2, 3, 4, 4]
    sinks = [s.object("sink").fixed_pose for s in task.scenes]
    assert len({p[1] for p in sinks}) == 5  # the sink stands somewhere else in each layout
    styles = {s.kitchen.style.cabinet for s in task.scenes}
    assert len(styles) == 5
    # the object's kinds in turn, trial by trial: every kitchen sees each of them
    kinds = dict(task.variants)["obj"]
    assert len(kinds) == 7
    for trial in range(50):
        concrete = task.for_trial(trial)
        kind = kinds[trial % 7]
        assert concrete.object("obj").kind == kind
        assert concrete.kitchen is task.scenes[task.scene_of(trial)].kitchen
        assert concrete.instruction == f"pick the {kind.replace('_', ' ')} from the counter and place it in the sink"
    for scene in range(5):
        assert {task.for_trial(t).object("obj").kind for t in range(50) if task.scene_of(t) == scene} == set(kinds)


@pytest.fixture(scope="module")
def sink_env():
    env = make_env(SUITE, "PnPCounterToSink", cameras=CAMS, image_size=32, privileged=True)
    yield env
    env.close()


def test_spaces_and_the_16d_state(sink_env) -> None:
    env = sink_env
    assert env.action_space.shape == (12,)
    assert env.observation_space["state"].shape == (16,)
    obs, info = env.reset(options={"trial": 12})
    assert env.scene_index == 1 and info["scene"] == "layout2_style2"
    s = obs["state"]
    base = env.scene.base_pose()[0]  # the base's centre site, as robosuite's base observables
    eef = obs["privileged"]["eef"][:3]
    np.testing.assert_allclose(s[0:3], eef - base, atol=1e-9)  # the base is not turned: base frame = world axes
    np.testing.assert_allclose(s[7:9], env.scene.gripper_qpos())
    np.testing.assert_allclose(s[9:12], base)
    for q in (s[3:7], s[12:16]):
        assert abs(np.linalg.norm(q) - 1.0) < 1e-9
    np.testing.assert_allclose(s[12:16], [0, 0, 0, 1], atol=1e-9)  # x y z w: the identity
    for cam in CAMS:
        assert obs[f"{cam}_image"].shape == (32, 32, 3)
    with pytest.raises(ValueError, match="12 values .*base 3, torso 1, base mode 1"):
        env.step(np.zeros(7))


def test_trials_restore_their_frozen_states(sink_env) -> None:
    env = sink_env
    hashes = json.loads(manifest_path(SUITE).read_text())["tasks"]["PnPCounterToSink"]["hashes"]
    task = load_suite(SUITE).task("PnPCounterToSink")
    for trial in (3, 27, 45):
        obs, info = env.reset(options={"trial": trial})
        assert info["init_state_hash"] == hashes[trial]
        assert env.scene_index == task.scene_of(trial)
        scene_task = task.for_trial(trial)
        assert obs["instruction"] == scene_task.instruction
        # the object starts on the sink's counter patch, within reach
        sink = scene_task.object("sink")
        patch = sink.model().regions["counter"]
        obj = obs["privileged"]["obj"][:3]
        assert abs(obj[0] - (sink.fixed_pose[0] + patch.center[0])) <= patch.half[0]
        assert abs(obj[1] - (sink.fixed_pose[1] + patch.center[1])) <= patch.half[1]
    with pytest.raises(ValueError, match="set in scene 2, not 0"):
        env.reset(options={"trial": 25, "scene": 0})


def test_each_trial_casts_its_own_object_and_parks_the_others(sink_env) -> None:
    env = sink_env
    task = load_suite(SUITE).task("PnPCounterToSink")
    seen = set()
    for trial in (20, 21, 22):  # one kitchen, three kinds: one compiled scene serves them all
        obs, _ = env.reset(options={"trial": trial})
        kind = task.kinds_of(trial)["obj"]
        seen.add(kind)
        assert env.task.object("obj").kind == kind and kind.replace("_", " ") in obs["instruction"]
        scene = env.scene
        obj = obs["privileged"]["obj"][:3]
        active = scene.object_index[f"obj__{kind}"]
        np.testing.assert_allclose(obj, scene.object_poses()[0][active])
        assert abs(obj[0]) < 0.4  # on the counter
        # the other kinds wait on the floor behind the kitchen's wall, out of the cameras' sight
        others = [n for n in scene.object_index if n.startswith("obj__") and n != f"obj__{kind}"]
        assert len(others) == 6
        pos = scene.object_poses()[0]
        assert all(pos[scene.object_index[n]][0] > 1.0 and pos[scene.object_index[n]][2] < 0.2 for n in others)
    assert len(seen) == 3 and env.scene_index == 2
    # a raw state is cast by the instance it puts in the kitchen
    st = env.scene.get_state()
    env.reset(options={"trial": 23})
    env.reset(options={"state": st})
    assert env.task.object("obj").kind == task.kinds_of(22)["obj"]


def test_objects_start_in_the_declared_part_of_their_region() -> None:
    # PnPCabToCounter: depth = [0.07, 0.18] behind the cabinet's opening, across = [-0.035, 0.035]
    task = load_suite(SUITE).task("PnPCabToCounter")
    assert task.object("obj").placement.area == ((0.07, 0.18), (-0.035, 0.035))
    env = make_env(SUITE, "PnPCabToCounter", cameras=(), privileged=True)
    try:
        depths, acrosses = [], []
        for trial in range(10):
            obs, _ = env.reset(options={"trial": trial})
            cab = env.task.object("cab")
            inside = cab.model().regions["inside"]
            x, y = obs["privileged"]["obj"][:2]  # the cabinet is not turned: table frame = world axes
            depths.append(x - (cab.fixed_pose[0] + inside.center[0] - inside.half[0]))
            acrosses.append(y - (cab.fixed_pose[1] + inside.center[1]))
        assert all(0.07 <= d <= 0.18 for d in depths) and all(-0.035 <= a <= 0.035 for a in acrosses)
        assert max(depths) - min(depths) > 0.04  # drawn, not fixed
    finally:
        env.close()


def test_frozen_trials_start_at_rest() -> None:
    # the robot's stand leaves the hand clear of the open drawer's front: nothing moves under a noop
    # (16 cm open with the robot at the default stand, the hand's start pushed it 4 cm shut)
    env = make_env(SUITE, "CloseDrawer", cameras=(), privileged=True)
    try:
        for trial in (0, 10, 11, 20, 30, 40):
            env.reset(options={"trial": trial})
            adr = env.scene.part_qpos_adr["drawers.drawer"]
            q0 = float(env.scene.mj_data.qpos[adr])
            for _ in range(30):
                env.advance(env.noop_action)
            assert abs(float(env.scene.mj_data.qpos[adr]) - q0) < 0.002, trial
    finally:
        env.close()


def test_base_mode_drives_the_base_and_holds_the_arm(sink_env) -> None:
    env = sink_env
    env.reset(options={"trial": 0})
    d = env.scene.mj_data
    adr = env.scene.base_qpos_adr
    base0, arm0 = d.qpos[adr].copy(), env.observe(cameras=())["state"][0:3].copy()
    drive = np.zeros(12)
    drive[0], drive[4], drive[5] = 0.5, 1.0, 1.0  # forward; base mode; an arm delta that must be ignored
    for _ in range(10):
        env.advance(drive)
    moved = d.qpos[adr] - base0
    assert moved[0] > 0.02
    np.testing.assert_allclose(env.observe(cameras=())["state"][0:3], arm0, atol=0.01)
    for _ in range(10):  # the base coasts to a stop
        env.advance(env.noop_action)
    base1 = d.qpos[adr].copy()
    arm = np.zeros(12)
    arm[0], arm[4], arm[5] = 0.5, -1.0, 1.0  # arm mode: the base command is ignored, the hand moves forward
    for _ in range(10):
        env.advance(arm)
    np.testing.assert_allclose(d.qpos[adr], base1, atol=2e-3)
    assert env.observe(cameras=())["state"][0] > arm0[0] + 0.05


def test_robocasa_convention_flips_the_kitchen_cameras(sink_env) -> None:
    env = sink_env
    obs, _ = env.reset(options={"trial": 5})
    enc = get_convention("robocasa").encode(obs)
    np.testing.assert_array_equal(enc["observation/image"], obs["robot0_agentview_left_image"][::-1])
    np.testing.assert_array_equal(enc["observation/image_right"], obs["robot0_agentview_right_image"][::-1])
    np.testing.assert_array_equal(enc["observation/wrist_image"], obs["robot0_eye_in_hand_image"][::-1])
    np.testing.assert_array_equal(enc["observation/state"], obs["state"])
    assert enc["prompt"] == obs["instruction"]


def _press(env, key: str, steps: int = 15, force: float = 25.0) -> None:
    """Push a button's body along its press axis with an external force, as a finger would."""
    scene = env.scene
    d = scene.mj_data
    fixture, part = key.split(".")
    body = scene.frame_ids[scene.frame_index[key]]
    axis = scene.mj_data.xmat[body].reshape(3, 3) @ np.asarray(env.task.object(fixture).model().part(part).axis)
    d.xfrc_applied[body, :3] = force * axis
    for _ in range(steps):
        env.advance(env.noop_action)
    d.xfrc_applied[body, :3] = 0.0
    for _ in range(15):
        env.advance(env.noop_action)


def test_microwave_buttons_latch_the_power() -> None:
    env = make_env(SUITE, "TurnOnMicrowave", cameras=(), privileged=True)
    try:
        env.reset(options={"trial": 0})
        power = env.scene.part_qpos_adr["microwave.power"]
        start = env.scene.part_qpos_adr["microwave.start_button"]
        assert env.scene.mj_data.qpos[power] == 0.0
        _, _, _, info = env.advance(env.noop_action)
        assert info["subgoals"]["TurnOn(microwave.power)"] is False
        _press(env, "microwave.start_button")
        assert env.scene.mj_data.qpos[power] == pytest.approx(0.01)
        assert env.scene.mj_data.qpos[start] < 0.002  # the spring pushed the button back out
        _, terminated, _, info = env.advance(env.noop_action)
        assert info["subgoals"]["TurnOn(microwave.power)"] is True
        assert info["subgoals"]["Away(microwave.start_button)"] is True and terminated
        _press(env, "microwave.stop_button")
        assert env.scene.mj_data.qpos[power] == 0.0
    finally:
        env.close()


def test_stove_knob_uses_robocasas_absolute_threshold() -> None:
    env = make_env(SUITE, "TurnOnStove", cameras=(), privileged=True)
    try:
        env.reset(options={"trial": 0})
        adr = env.scene.part_qpos_adr["stove.knob_front_left"]
        truth = {}
        for q in (0.30, 0.40, 2 * math.pi - 0.40, 2 * math.pi - 0.30):
            env.scene.mj_data.qpos[adr] = q
            mujoco.mj_forward(env.scene.mj_model, env.scene.mj_data)
            truth[q] = env._evaluate()["TurnOn(stove.knob_front_left)"]
        assert list(truth.values()) == [False, True, True, False]
    finally:
        env.close()


def _suite_copy(tmp_path: Path, edit) -> Path:
    text = (suites_dir() / f"{SUITE}.toml").read_text()
    path = tmp_path / "bad.toml"
    path.write_text(edit(text))
    return path


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace('robot_at = "sink"', 'robot_at = "snik"', 1), "unknown fixture 'snik'.*did you mean 'sink'"),
    (lambda t: t.replace("coffee = 2.195, sink = 1.505", "coffee = 2.195, sink = 2.1"), "overlap"),
    (lambda t: t.replace('floor_texture = "gradient"', 'floor_texture = "marble"', 1), "unknown floor texture"),
    (lambda t: t.replace('name = "PnPCounterToCab"', 'name = "pnp_counter_to_cab"'), "CamelCase"),
    (lambda t: t.replace('"In(obj, sink.basin)"', '"In(obj, sink.bowl)"'), "no region 'bowl'.*basin"),
    (lambda t: t.replace("cab = { door = 1.4 }", "cab = { door = 2.5 }"), r"within \[0.0, 1.8\]"),
    (lambda t: t.replace('at = "cab.inside", depth = [0.07, 0.18]', 'at = "cab.inside", depth = [0.02, 0.18]'),
     r"PnPCabToCounter.*objects\.obj\.depth.*across the region's walls.*within \[0\.050, 0\.275\]"),
    (lambda t: t.replace("across = [-0.035, 0.035]", "across = [0.035, -0.035]"), r"objects\.obj\.across.*low <= high"),
    (lambda t: t.replace("robot_back = 0.20", "robot_back = 0.9"), r"CloseDrawer.*robot_back.*within \[0, 0\.4\]"),
    (lambda t: t.replace('at = "microwave.counter", depth = [0.035, 0.085]', 'at = "microwave.counter", depth = [0.035, 0.2]'),
     r"PnPCounterToMicrowave.*centre off the region.*within \[0\.000, 0\.140\]"),
])
def test_suite_file_mistakes_are_named(tmp_path: Path, edit, message) -> None:
    path = _suite_copy(tmp_path, edit)
    with pytest.raises(SuiteFileError, match=message):
        load_suite(path)


SNIPPET = """
import numpy as np
from gdbench.families.gym import make_env
env = make_env("robocasa_h50", "OpenDrawer", cameras=(), privileged=True)
env.reset(options={"trial": 31})
print("init", env.state_hash())
actions = np.random.default_rng(7).uniform(-1, 1, (25, 12))
actions[:, 4] = np.where(np.arange(25) % 5 == 0, 1.0, -1.0)  # now and then the base drives
for a in actions:
    env.step(a)
print("final", env.state_hash())
env.close()
"""


def test_kitchen_rollouts_identical_across_processes() -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("GDBENCH_")}
    procs = [subprocess.Popen([sys.executable, "-c", SNIPPET], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, env=env, cwd=REPO_DIR) for _ in range(2)]
    outs = []
    for p in procs:
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
        outs.append(dict(line.split() for line in out.splitlines() if line.startswith(("init ", "final "))))
    assert outs[0] == outs[1]
    assert outs[0]["init"] != outs[0]["final"]


# one task of each group, in a later kitchen than the first: the scripted expert solves them by real
# motions against the joints (the full 50-trial bars are measured by `gdbench run --suite robocasa_h50
# --policy scripted`, reported in the closing note)
EXPERT_CASES = [("CloseSingleDoor", 33), ("TurnOnStove", 41), ("TurnOffStove", 17)]


@pytest.mark.parametrize("task, trial", EXPERT_CASES)
def test_scripted_expert_solves_kitchen_tasks(task: str, trial: int) -> None:
    from gdbench.policies.registry import load_card, make_policy
    from gdbench.protocol.episode import run_episode

    env = make_env(SUITE, task, cameras=(), privileged=True)
    policy = make_policy(load_card("scripted"))
    try:
        spec = load_suite(SUITE).task(task)
        result = run_episode(env, policy, spec, trial, "scripted")
        assert result.error is None, result.error
        assert result.success, (task, trial, result.subgoals)
        assert result.steps < spec.settle_steps + spec.max_steps
    finally:
        env.close()
