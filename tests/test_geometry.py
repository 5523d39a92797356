"""Rotation helpers against MuJoCo's own conversions and robosuite's ``quat2axisangle``."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from robosuite.utils.transform_utils import quat2axisangle

from gdbench.geometry import (
    mat_to_axis_angle,
    positive_w,
    quat_to_mat,
    quat_xyzw_to_axis_angle,
    rot_z,
    wxyz_to_xyzw,
)


def _mj_mat(q: np.ndarray) -> np.ndarray:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, q)
    return out.reshape(3, 3)


@pytest.mark.parametrize("seed", range(20))
def test_quat_to_mat_and_axis_angle_roundtrip(seed: int) -> None:
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    angle = rng.uniform(0, np.pi) if seed < 18 else np.pi - 1e-9 * seed
    q = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])
    r = quat_to_mat(q)
    assert np.allclose(r, _mj_mat(q), atol=1e-12)
    aa = mat_to_axis_angle(r)
    q2 = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q2, aa / np.linalg.norm(aa), np.linalg.norm(aa))
    assert np.allclose(_mj_mat(q2), r, atol=1e-6)


def test_rot_z() -> None:
    assert np.allclose(rot_z(np.pi / 2) @ [1, 0, 0], [0, 1, 0])
    assert np.allclose(mat_to_axis_angle(np.eye(3)), 0)


# a half turn about this axis, tipped to w = +eps or w = -eps (the hand pointing down)
HALF_TURN_AXIS = np.array([0.998, 0.0002, 0.0636]) / np.linalg.norm([0.998, 0.0002, 0.0636])


def _half_turn_xyzw(w: float) -> np.ndarray:
    return np.concatenate([math.sqrt(1.0 - w * w) * HALF_TURN_AXIS, [w]])


@pytest.mark.parametrize("eps", [1e-3, 1.6e-5, 1e-9])
def test_axis_angle_at_a_half_turn_keeps_the_quaternions_sign(eps: float) -> None:
    """robosuite's formula: xyz * 2 acos(w) / sqrt(1 - w^2), no w >= 0: both sides of w = 0 stay
    near pi * axis (angle pi - 2 eps and pi + 2 eps, to first order), neither is flipped."""
    plus, minus = _half_turn_xyzw(+eps), _half_turn_xyzw(-eps)
    got_plus, got_minus = quat_xyzw_to_axis_angle(plus), quat_xyzw_to_axis_angle(minus)
    np.testing.assert_allclose(got_plus, HALF_TURN_AXIS * 2 * math.acos(eps), rtol=0, atol=1e-12)
    np.testing.assert_allclose(got_minus, HALF_TURN_AXIS * 2 * math.acos(-eps), rtol=0, atol=1e-12)
    np.testing.assert_allclose(got_plus, quat2axisangle(plus.copy()), rtol=0, atol=1e-12)
    np.testing.assert_allclose(got_minus, quat2axisangle(minus.copy()), rtol=0, atol=1e-12)
    assert np.linalg.norm(got_plus - got_minus) < 4.1 * eps  # continuous through w = 0
    assert np.dot(got_plus, got_minus) > 0  # a w >= 0 rule would point got_minus the other way


@pytest.mark.parametrize("seed", range(10))
def test_axis_angle_is_robosuites_quat2axisangle(seed: int) -> None:
    q = np.random.default_rng(seed).normal(size=4)
    q /= np.linalg.norm(q)  # either sign of w
    before = q.copy()
    np.testing.assert_allclose(quat_xyzw_to_axis_angle(q), quat2axisangle(q.copy()), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(q, before)  # unlike robosuite's, the input is not clipped in place


def test_axis_angle_edge_cases() -> None:
    np.testing.assert_array_equal(quat_xyzw_to_axis_angle(np.array([0.0, 0.0, 0.0, 1.0])), np.zeros(3))
    np.testing.assert_array_equal(quat_xyzw_to_axis_angle(np.array([0.0, 0.0, 0.0, 1.0 + 1e-12])), np.zeros(3))
    np.testing.assert_allclose(quat_xyzw_to_axis_angle(np.array([1.0, 0.0, 0.0, 0.0])), [math.pi, 0, 0])
    with pytest.raises(ValueError, match="shape \\(4,\\), got \\(3,\\)"):
        quat_xyzw_to_axis_angle(np.zeros(3))


def test_quaternion_order_and_sign_helpers() -> None:
    np.testing.assert_array_equal(wxyz_to_xyzw(np.array([4.0, 1.0, 2.0, 3.0])), [1.0, 2.0, 3.0, 4.0])
    np.testing.assert_array_equal(positive_w(np.array([1.0, 2.0, 3.0, -0.5])), [-1.0, -2.0, -3.0, 0.5])
    np.testing.assert_array_equal(positive_w(np.array([1.0, 2.0, 3.0, 0.5])), [1.0, 2.0, 3.0, 0.5])
