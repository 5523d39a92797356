"""Rotation helpers against MuJoCo's own conversions."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from gdbench.geometry import mat_to_axis_angle, quat_to_mat, rot_z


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
