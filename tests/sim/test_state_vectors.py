"""gdbench's state vectors against robosuite's own observables of the same robot and sim.

The LIBERO 8-D state must be what openpi's LIBERO client sends:
``concat(robot0_eef_pos, quat2axisangle(robot0_eef_quat), robot0_gripper_qpos)``; the RoboCasa
16-D state must be robosuite 1.5's ``robot0_base_to_eef_pos``, ``robot0_base_to_eef_quat``,
``robot0_gripper_qpos``, ``robot0_base_pos``, ``robot0_base_quat``. The reference values come from
robosuite's code path: the robot's ``setup_observables()`` sensors (which gdbench's scene does not
install) and ``robosuite.utils.transform_utils.quat2axisangle``.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from robosuite.utils import transform_utils as T

import gdbench.sim  # noqa: F401 - selects the headless GL backend before MuJoCo loads
from gdbench.families.gym import make_env
from gdbench.geometry import mat_to_axis_angle

ROBOCASA_KEYS = ("robot0_base_to_eef_pos", "robot0_base_to_eef_quat", "robot0_gripper_qpos",
                 "robot0_base_pos", "robot0_base_quat")
FLOAT32 = 2e-6  # robosuite's mat2quat works in float32


def robosuite_observations(scene) -> dict[str, np.ndarray]:
    """Every proprioceptive observable robosuite defines for the scene's robot, read now."""
    cache: dict[str, np.ndarray] = {}
    out = {}
    for name, observable in scene.robots[0].setup_observables().items():
        observable.update(0.0, cache, force=True)
        out[name] = np.array(observable.obs, dtype=np.float64)
    return out


def openpi_libero_state(scene) -> np.ndarray:
    """openpi's LIBERO client's ``observation/state`` from robosuite's observables."""
    o = robosuite_observations(scene)
    return np.concatenate([o["robot0_eef_pos"], T.quat2axisangle(o["robot0_eef_quat"].copy()),
                           o["robot0_gripper_qpos"]])


def hand_w(scene) -> float:
    """w of robosuite's ``robot0_eef_quat`` (x y z w)."""
    return float(robosuite_observations(scene)["robot0_eef_quat"][3])


def _steps(env, action: np.ndarray, n: int) -> None:
    for _ in range(n):
        env.step(action)


# ----------------------------------------------------------------------------- LIBERO 8-D


@pytest.fixture(scope="module")
def libero_env() -> Iterator:
    env = make_env("libero_spatial", "table_center", cameras=())
    yield env
    env.close()


def _libero_states(env) -> Iterator[tuple[str, float]]:
    """Drive the arm through several states (yielding a label and the hand's w at each)."""
    env.reset(options={"trial": 0})
    yield "trial 0 after reset", hand_w(env.scene)
    rng = np.random.default_rng(0)
    for k in range(3):
        a = rng.uniform(-0.5, 0.5, 7)
        a[6] = 1.0 if k == 1 else -1.0
        _steps(env, a, 5)
        yield f"random actions {k}", hand_w(env.scene)
    for trial, rx in ((1, -0.01), (1, 0.01)):  # the hand pointing down, tipped either way about x
        env.reset(options={"trial": trial})
        _steps(env, np.array([0, 0, 0, rx, 0, 0, -1.0]), 3)
        yield f"trial {trial} hand down, rx {rx:+}", hand_w(env.scene)


def test_libero_state_is_openpis(libero_env) -> None:
    env = libero_env
    seen = []
    for label, w in _libero_states(env):
        state = env.observe(cameras=())["state"]
        official = openpi_libero_state(env.scene)
        np.testing.assert_allclose(state, official, rtol=0, atol=1e-12, err_msg=label)
        seen.append(w)
    assert any(0 < w < 0.05 for w in seen) and any(-0.05 < w < 0 for w in seen), \
        f"the states did not cover the hand-down half turn on both sides of w = 0: {seen}"


def test_libero_state_is_not_the_grip_sites_orientation(libero_env) -> None:
    """The check above can tell hand body from grip site: their orientations differ (a quarter turn about the hand axis)."""
    env = libero_env
    env.reset(options={"trial": 0})
    state = env.observe(cameras=())["state"]
    site = mat_to_axis_angle(env.scene.eef_pose()[1])
    assert np.linalg.norm(state[3:6] - site) > 0.5
    np.testing.assert_allclose(state[:3], robosuite_observations(env.scene)["robot0_eef_pos"], atol=0)


def test_hand_down_state_does_not_flip_with_the_sign_of_w(libero_env) -> None:
    """The same pose, tipped 1 mrad either way, gives nearby states (a w >= 0 rule gave ~2 pi apart)."""
    env = libero_env
    states, ws = [], []
    for rx in (-0.01, 0.01):
        env.reset(options={"trial": 1})
        _steps(env, np.array([0, 0, 0, rx, 0, 0, -1.0]), 3)
        states.append(env.observe(cameras=())["state"][3:6])
        ws.append(hand_w(env.scene))
    assert ws[0] > 0 > ws[1], ws
    assert np.linalg.norm(states[0] - states[1]) < 0.1, states
    assert abs(np.linalg.norm(states[0]) - np.pi) < 0.1  # both near a half turn


# ----------------------------------------------------------------------------- RoboCasa 16-D


def _robocasa_reference(scene) -> np.ndarray:
    o = robosuite_observations(scene)
    return np.concatenate([o[k] for k in ROBOCASA_KEYS])


def _same_quat(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal up to float32 precision; at w ~ 0 float32 may pick either sign, so compare up to sign."""
    return bool(np.allclose(a, b, atol=FLOAT32) or (abs(b[3]) < 1e-5 and np.allclose(a, -b, atol=FLOAT32)))


def test_robocasa_state_is_robosuites_observables() -> None:
    env = make_env("robocasa_h50", "OpenDrawer", cameras=())
    try:
        env.reset(options={"trial": 0})
        checked = []
        turn = np.zeros(12)
        turn[[0, 2, 4, 11]] = (0.3, 0.6, 1.0, -1.0)  # base mode: drive forward while turning
        arm = np.zeros(12)
        arm[[4, 5, 7, 8, 9, 11]] = (-1.0, 0.3, -0.2, 0.1, 0.2, 1.0)  # arm mode: move, tilt, close
        for label, action, n in (("trial 0 after reset", None, 0), ("base driven and turned", turn, 15),
                                 ("arm moved and tilted", arm, 10)):
            if action is not None:
                _steps(env, action, n)
            state = env.observe(cameras=())["state"]
            ref = _robocasa_reference(env.scene)
            for part, sl in (("base_to_eef_pos", slice(0, 3)), ("gripper_qpos", slice(7, 9)),
                             ("base_pos", slice(9, 12))):
                np.testing.assert_allclose(state[sl], ref[sl], rtol=0, atol=1e-9, err_msg=f"{label}: {part}")
            for part, sl in (("base_to_eef_quat", slice(3, 7)), ("base_quat", slice(12, 16))):
                assert _same_quat(state[sl], ref[sl]), f"{label}: {part} {state[sl]} vs robosuite {ref[sl]}"
            checked.append(ref[12:16])
        # the base did turn (so the base frame is not the world's) and stands on its centre site
        assert abs(checked[1][2]) > 0.05, checked
        assert abs(ref[11] - 0.9) < 0.05
    finally:
        env.close()
