"""Sidecars on synthetic frames with a known motion: Farneback flow, pseudo scene flow, masks."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from gdbench.demos.sidecars import episode_sidecars, optical_flow, scene_flow
from gdbench.geometry import backproject, intrinsics

H = W = 96


def texture(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.integers(0, 256, (H, W, 3)).astype(np.uint8), (0, 0), 2.0)
    return cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX)


def shift(img: np.ndarray, dx: float, dy: float) -> np.ndarray:
    m = np.float32([[1, 0, dx], [0, 1, dy]])
    return cv2.warpAffine(img, m, (W, H), borderMode=cv2.BORDER_REFLECT)


def test_intrinsics_and_backprojection() -> None:
    K = intrinsics(45.0, H, W)
    assert K[0, 0] == pytest.approx(0.5 * H / np.tan(np.deg2rad(22.5)))
    pts = backproject(np.full((H, W), 2.0), K)
    centre = pts[(H - 1) // 2, (W - 1) // 2]
    assert abs(centre[0]) < 0.02 and abs(centre[1]) < 0.02 and centre[2] == 2.0
    # the image's top row is above the optical axis (y down), at the half field of view
    assert pts[0, (W - 1) // 2, 1] == pytest.approx(-2.0 * np.tan(np.deg2rad(22.5)) * (H - 1) / H, rel=1e-6)


def test_flow_of_a_known_translation() -> None:
    a = texture()
    b = shift(a, 3.0, -2.0)
    f = optical_flow(a, b)
    inner = f[15:-15, 15:-15]
    assert np.median(inner[..., 0]) == pytest.approx(3.0, abs=0.15)
    assert np.median(inner[..., 1]) == pytest.approx(-2.0, abs=0.15)


def test_scene_flow_of_a_translating_plane() -> None:
    """A fronto-parallel plane at 1.5 m moving sideways: 3 px at f px/m is 3 * 1.5 / f metres."""
    K = intrinsics(45.0, H, W)
    a, depth = texture(1), np.full((H, W, 1), 1.5, np.float32)
    f = optical_flow(a, shift(a, 3.0, 0.0))
    sf, mask = scene_flow(depth, depth, f, K)
    inner = mask[15:-15, 15:-15]
    assert inner.mean() > 0.99
    dx = np.median(sf[15:-15, 15:-15, 0][inner])
    assert dx == pytest.approx(3.0 * 1.5 / K[0, 0], rel=0.06)
    assert np.abs(np.median(sf[15:-15, 15:-15, 1:][inner], axis=0)).max() < 2e-3


def test_scene_flow_of_a_plane_moving_away() -> None:
    K = intrinsics(60.0, H, W)
    zero = np.zeros((H, W, 2), np.float32)
    sf, mask = scene_flow(np.full((H, W), 1.0), np.full((H, W), 1.1), zero, K)
    assert mask.all()
    np.testing.assert_allclose(sf[..., 2], 0.1, atol=1e-6)
    # off-axis pixels move outwards with depth: x grows by 10%
    x0 = backproject(np.full((H, W), 1.0), K)[..., 0]
    np.testing.assert_allclose(sf[..., 0], 0.1 * x0, atol=1e-6)


def test_mask_rules_zero_the_invalid_vectors() -> None:
    K = intrinsics(45.0, H, W)
    d0 = np.full((H, W), 1.0)
    d0[0:10, 0:10] = np.inf  # no geometry (background)
    d0[20:30, 20:30] = 20.0  # beyond the depth range
    d1 = np.full((H, W), 1.0)
    flow = np.zeros((H, W, 2), np.float32)
    flow[:, -5:, 0] = 10.0  # the right edge flows out of the image
    sf, mask = scene_flow(d0, d1, flow, K)
    assert not mask[0:10, 0:10].any() and not mask[20:30, 20:30].any() and not mask[:, -5:].any()
    assert mask[50:60, 50:60].all()
    assert np.all(sf[~mask] == 0.0)


def test_world_frame_cancels_a_moving_camera() -> None:
    """The camera slides 5 cm right over a static plane: in the world the scene does not move."""
    K = intrinsics(45.0, H, W)
    depth = np.full((H, W), 1.0)
    px = 0.05 * K[0, 0] / 1.0  # the image moves left by this many pixels
    flow = np.zeros((H, W, 2), np.float32)
    flow[..., 0] = -px
    e0, e1 = np.eye(4), np.eye(4)
    e1[0, 3] = 0.05
    sf_cam, _ = scene_flow(depth, depth, flow, K)
    sf_world, mask = scene_flow(depth, depth, flow, K, cam0_to_world=e0, cam1_to_world=e1)
    assert np.median(sf_cam[..., 0][mask]) == pytest.approx(-0.05, abs=1e-3)
    assert np.abs(sf_world[mask]).max() < 1e-3


def test_episode_sidecars_shapes() -> None:
    rgb = np.stack([shift(texture(2), float(t), 0.0) for t in range(4)])
    depth = np.full((4, H, W, 1), 1.2, np.float32)
    out = episode_sidecars(rgb, depth, intrinsics(45.0, H, W))
    assert out["flow"].shape == (3, H, W, 2) and out["scene_flow"].shape == (3, H, W, 3)
    assert out["mask"].shape == (3, H, W) and out["mask"].dtype == bool and out["depth"].shape == (4, H, W, 1)


def test_raw_row_order_gives_the_same_world_flow() -> None:
    """Maps stored bottom row first (gdbench's raw renders) give the scene flow of the upright ones."""
    K = intrinsics(45.0, H, W)
    v, u = np.mgrid[0:H, 0:W]
    d0 = 1.0 + 0.002 * u + 0.001 * v  # a slanted plane
    d1 = d0 + 0.05
    flow = np.zeros((H, W, 2), np.float32)
    flow[..., 1] = 1.5  # downwards in the upright image
    e = np.eye(4)
    up, m_up = scene_flow(d0, d1, flow, K, cam0_to_world=e, cam1_to_world=e)
    raw_flow = flow[::-1].copy()
    raw_flow[..., 1] *= -1  # downwards upright is upwards in raw rows
    raw, m_raw = scene_flow(d0[::-1], d1[::-1], raw_flow, K, cam0_to_world=e, cam1_to_world=e, raw_rows=True)
    np.testing.assert_array_equal(m_raw[::-1], m_up)
    np.testing.assert_allclose(raw[::-1][m_up], up[m_up], atol=1e-5)
