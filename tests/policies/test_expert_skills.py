"""Skills of the scripted expert in isolation (pure numpy: hand-made poses, no simulator)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gdbench.policies.base import TaskInfo
from gdbench.policies.expert import ROBOTS, ExpertTaskError, ScriptedExpert
from gdbench.policies.expert.articulated import joint_done
from gdbench.policies.expert.doors import Leaf, is_door
from gdbench.policies.expert.grasp import plan_grasp
from gdbench.policies.expert.motion import CLOSE, POS_SCALE, Goal, Hand, Phase, Scene, rotate
from gdbench.policies.expert.push import Push
from gdbench.suites.goals import JOINT_STATES

IDENTITY = [1.0, 0.0, 0.0, 0.0]  # (w, x, y, z)


def _box(grasp: dict | None, top: float = 0.03) -> dict:
    return {"kind": "box", "fixture": False, "half_size": [0.02, 0.04, top], "bottom": -top, "top": top,
            "radius": 0.045, "grasp": grasp, "regions": {"top": {"center": [0, 0, top], "half": [0.02, 0.04, 0]}},
            "parts": {}}


def _hand() -> Hand:
    return Hand(np.array([-0.1, 0.0, 1.0]))


def test_servo_limits_speed_and_scales_rotation() -> None:
    hand = _hand()
    hand.speed = 0.5
    a = hand.servo(np.zeros(3), np.eye(3), np.array([1.0, 0.0, 0.0]), np.eye(3), CLOSE)
    assert a.shape == (7,) and a[6] == CLOSE
    assert np.allclose(a[:3], [0.5, 0.0, 0.0])
    small = hand.servo(np.zeros(3), np.eye(3), np.array([0.01, 0.0, 0.0]), np.eye(3), CLOSE)
    assert np.allclose(small[:3], [0.01 / POS_SCALE, 0.0, 0.0])
    turn = np.array([[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]])  # pi about z: scaled onto z only
    dr = hand.servo(np.zeros(3), np.eye(3), np.zeros(3), turn, CLOSE)[3:6]
    assert np.isclose(np.max(np.abs(dr)), 1.0) and np.allclose(dr[:2], 0.0)


def test_rotate_is_rodrigues() -> None:
    v = rotate(np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]), math.pi / 2)
    assert np.allclose(v, [0.0, 1.0, 0.0])


@pytest.mark.parametrize("pred", list(JOINT_STATES))
def test_joint_done_uses_the_predicates_thresholds(pred: str) -> None:
    spec = {"closed": 0.0, "opened": 2.0, "on_range": None}
    compare, threshold = JOINT_STATES[pred]
    inside, outside = (threshold + 0.01, threshold - 0.01) if compare == "ge" else (threshold - 0.01, threshold + 0.01)
    assert joint_done(spec, pred, 2.0 * inside, 0.0)
    assert not joint_done(spec, pred, 2.0 * outside, 0.0)
    assert not joint_done(spec, pred, 2.0 * inside, 0.02)  # a margin past the threshold


def test_box_is_grasped_across_its_narrow_axis() -> None:
    objects = {"box": _box({"kind": "body", "z": 0.02, "axis": 0, "radius": 0.0, "round": False})}
    yaw = math.radians(30.0)
    quat = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    scene = Scene(objects, {"box": [0.1, 0.2, 0.9, *quat]})
    hand = _hand()
    memo, bottom = plan_grasp(scene, hand, Goal("On", "box", "plate", "top", 0, ()))
    assert np.isclose(bottom, 0.87)
    assert np.allclose(memo["point"], [0.1, 0.2, 0.89])
    closing = hand.axis0 + memo["yaw"]  # the fingers close along the box's x (its narrow side)
    assert np.isclose(math.remainder(closing - yaw, math.pi), 0.0)


def test_push_sets_up_behind_the_object_on_the_line_to_the_target() -> None:
    plate = _box(None, top=0.01)
    target = _box(None) | {"fixture": True}
    scene = Scene({"plate": plate, "mat": target}, {"plate": [0.0, 0.0, 0.9, *IDENTITY], "mat": [0.3, 0.0, 0.87, *IDENTITY]})
    hand, ph = _hand(), Phase()
    goal_pos, _, grip = Push().step(scene, hand, ph, Goal("On", "plate", "mat", "top", 0, ()), np.array([0.0, 0.0, 1.2]))
    assert grip == CLOSE and ph.name == "approach" and ph.steps == 1
    assert np.isclose(goal_pos[0], -(plate["radius"] + 0.03)) and np.isclose(goal_pos[1], 0.0)  # behind, -x
    assert goal_pos[2] > 0.9 + plate["top"]  # above the plate while setting up


def test_push_sets_up_inside_the_rim_when_something_stands_behind_the_object() -> None:
    plate = _box(None, top=0.01)
    target = _box(None) | {"fixture": True}
    cabinet = _box(None, top=0.1) | {"fixture": True, "half_size": [0.1, 0.1, 0.1]}
    priv = {"plate": [0.0, 0.0, 0.9, *IDENTITY], "mat": [0.3, 0.0, 0.87, *IDENTITY]}
    goal = Goal("On", "plate", "mat", "top", 0, ())
    free = Push().step(Scene({"plate": plate, "mat": target}, priv), _hand(), Phase(), goal, np.array([0.0, 0.0, 1.2]))
    # a cabinet 12 cm behind the plate (the gap is narrower than the hand): the fingers set up inside
    # the rim on the target's side, just below its top, and press it outwards
    scene = Scene({"plate": plate, "mat": target, "cab": cabinet}, {**priv, "cab": [-0.18, 0.0, 0.9, *IDENTITY]})
    hand, ph = _hand(), Phase()
    Push().step(scene, hand, ph, goal, np.array([0.0, 0.0, 1.2]))
    ph.enter("push_down")
    inside, _, grip = Push().step(scene, hand, ph, goal, np.array([0.0, 0.0, 1.2]))
    assert np.isclose(free[0][0], -(plate["radius"] + 0.03))
    assert grip == CLOSE and np.isclose(inside[0], plate["radius"] - 0.03) and np.isclose(inside[1], 0.0)
    assert np.isclose(inside[2], 0.9 + plate["top"] - 0.008)


def test_door_leaf_turns_about_its_hinge() -> None:
    spec = {"joint": "hinge", "axis": [0, 0, 1], "handle": [0.0, -0.3, 0.0], "closed": 0.0, "opened": 1.5}
    assert is_door(spec) and not is_door(spec | {"handle": [0.0, 0.02, 0.0]})
    objects = {"cab": {"parts": {"door": spec}, "top": 0.4}}
    scene = Scene(objects, {"cab": [0.5, 0.0, 0.5, *IDENTITY], "cab.door": [0.4, 0.2, 0.5, *IDENTITY, 0.0]})
    leaf = Leaf(scene, "cab", "door")
    d0, n0 = leaf.at(0.0)
    assert np.allclose(d0, [0.0, -1.0, 0.0]) and np.allclose(n0, [-1.0, 0.0, 0.0])  # closed: across, facing -x
    d1, _ = leaf.at(math.pi / 2)
    assert np.allclose(d1, [1.0, 0.0, 0.0])  # opened a quarter turn about +z
    assert np.isclose(leaf.push_z, 0.9 - 0.045)


def test_family_picks_the_robot_and_unknown_families_are_refused() -> None:
    assert set(ROBOTS) == {"libero", "robocasa", "official_libero"}
    expert = ScriptedExpert()
    with pytest.raises(ExpertTaskError, match="metaworld"):
        expert.reset(TaskInfo("mt10", "reach", "reach", (), action_dim=4, family="metaworld"))
    with pytest.raises(ExpertTaskError, match="12-D"):
        expert.reset(TaskInfo("h50", "t", "t", (), action_dim=7, family="robocasa"))
    expert.reset(TaskInfo("h50", "t", "t", (), action_dim=12, family="robocasa"))
    priv = {"eef": [0.2, 0.1, 1.1, 0.0, 1.0, 0.0, 0.0]}
    action = expert.act({"privileged": priv})
    assert action.shape == (1, 12) and list(action[0, :5]) == [0.0, 0.0, 0.0, 0.0, -1.0]
    assert np.allclose(expert.hand.home, [0.2, 0.1, 1.1])  # a mobile robot's home is where its hand starts
