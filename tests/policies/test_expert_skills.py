"""Skills of the scripted expert in isolation (pure numpy: hand-made poses, no simulator)."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest

import gdbench.policies.expert as expert_pkg
from gdbench.policies.base import TaskInfo
from gdbench.policies.expert import ROBOTS, ExpertTaskError, ScriptedExpert
from gdbench.policies.expert.articulated import joint_done
from gdbench.policies.expert.doors import Leaf, is_door
from gdbench.policies.expert.grasp import plan_grasp
from gdbench.policies.expert.motion import CLOSE, OPEN, POS_SCALE, Goal, Hand, Scene, rotate
from gdbench.policies.expert.phases import NEXT_GOAL, Ladder, Phase, Progress, SkillStep, held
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
    grasp = plan_grasp(scene, hand, Goal("On", "box", "plate", "top", 0, ()))
    assert np.isclose(grasp.bottom, 0.87) and grasp.kind == "body"
    assert np.allclose(grasp.point, [0.1, 0.2, 0.89]) and np.allclose(grasp.offset, [0.0, 0.0, -0.01])
    closing = hand.axis0 + grasp.yaw  # the fingers close along the box's x (its narrow side)
    assert np.isclose(math.remainder(closing - yaw, math.pi), 0.0)


def test_push_sets_up_behind_the_object_on_the_line_to_the_target() -> None:
    plate = _box(None, top=0.01)
    target = _box(None) | {"fixture": True}
    scene = Scene({"plate": plate, "mat": target}, {"plate": [0.0, 0.0, 0.9, *IDENTITY], "mat": [0.3, 0.0, 0.87, *IDENTITY]})
    hand, ph = _hand(), Progress()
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
    free = Push().step(Scene({"plate": plate, "mat": target}, priv), _hand(), Progress(), goal, np.array([0.0, 0.0, 1.2]))
    # a cabinet 12 cm behind the plate (the gap is narrower than the hand): the fingers set up inside
    # the rim on the target's side, just below its top, and press it outwards
    scene = Scene({"plate": plate, "mat": target, "cab": cabinet}, {**priv, "cab": [-0.18, 0.0, 0.9, *IDENTITY]})
    hand, ph = _hand(), Progress()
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


class _Walk(SkillStep):
    """A step of the test ladders below: the hand at ``x`` along a line, a ``flag`` for branches."""

    def __init__(self, ph: Progress, x: float, flag: bool = False) -> None:
        super().__init__(Scene({}, {}), _hand(), ph, Goal("On", "a", "b", "top", 0, ()), np.array([x, 0.0, 1.0]))
        self.x, self.flag = x, flag


def _to(x: float):
    return lambda c: (np.array([x, 0.0, 1.0]), 0.0, OPEN)


WALK = Ladder(
    Phase("approach", _to(1.0), speed=0.7, exit=lambda c: "hold" if c.flag else c.x >= 1.0, timeout=3, then="grip"),
    Phase("grip", _to(2.0), exit=held(2), then="carry"),
    Phase("carry", _to(3.0), speed=0.4, exit=lambda c: c.x >= 3.0, then="drop"),
    Phase("drop", _to(4.0), eager=True, exit=held(1)),
    Phase("hold", _to(5.0), timeout=1, then="approach"),
)


def test_a_ladder_moves_on_by_its_exit_tests_timeouts_and_branches() -> None:
    ph = Progress()
    steps = []

    def tick(x: float, flag: bool = False) -> tuple[str, int, float]:
        ph.steps += 1
        c = _Walk(ph, x, flag)
        target = WALK.step(ph, c)
        steps.append((ph.name, ph.steps, float(target[0][0]), c.hand.speed))
        return steps[-1]

    assert tick(0.0) == ("approach", 1, 1.0, 0.7)  # the phase's target, its speed set
    assert tick(1.0) == ("grip", 0, 1.0, 0.7)  # its exit test passed: the next phase counts from 0 (the step is the old one's)
    assert tick(1.0)[:2] == ("grip", 1) and tick(1.0)[:2] == ("carry", 0)  # held for 2 steps
    assert tick(1.5) == ("carry", 1, 3.0, 0.4)
    assert tick(3.0) == ("drop", 0, 4.0, 0.4)  # an eager phase acts on the step it is entered
    assert tick(3.0)[:2] == ("approach", 0) and ph.finished  # the last phase's then: the goal is met
    ph = Progress()
    for _ in range(3):
        tick(0.0)
    assert ph.name == "approach" and tick(0.0)[:2] == ("grip", 0)  # timed out: after more than 3 steps
    ph = Progress()
    assert tick(1.0, flag=True)[:2] == ("hold", 0)  # a branch wins over the exit test (and the timeout)
    assert tick(0.0)[:2] == ("hold", 1) and tick(0.0)[:2] == ("approach", 0)  # only a timeout ends it


def test_ladders_refuse_unknown_phases() -> None:
    with pytest.raises(ValueError, match="'nowhere'"):
        Ladder(Phase("approach", _to(0.0), then="nowhere"))
    with pytest.raises(ValueError, match="repeat"):
        Ladder(Phase("approach", _to(0.0)), Phase("approach", _to(1.0)))
    lost = Ladder(Phase("approach", _to(0.0), exit=lambda c: "elsewhere"))
    ph = Progress()
    with pytest.raises(AssertionError, match="unknown phase elsewhere"):
        lost.step(ph, _Walk(ph, 0.0))
    ph.enter("gone")
    with pytest.raises(AssertionError, match="unknown phase gone"):
        WALK.step(ph, _Walk(ph, 0.0))
    assert WALK.with_phases(Phase("hold", _to(6.0))).phases["hold"].then == NEXT_GOAL


def test_no_function_of_the_expert_is_over_60_lines() -> None:
    long = []
    for path in sorted(Path(expert_pkg.__file__).parent.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno - node.lineno >= 60:
                long.append(f"{path.name}:{node.lineno} {node.name} ({node.end_lineno - node.lineno + 1} lines)")
    assert not long, long
