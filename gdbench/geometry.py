"""Small rotation and geometry helpers shared by every layer (numpy only; no simulator)."""

from __future__ import annotations

import math

import numpy as np


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a (w, x, y, z) quaternion."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    """A (w, x, y, z) quaternion (MuJoCo's order) as (x, y, z, w) (robosuite's and RoboCasa's)."""
    return np.array([q[1], q[2], q[3], q[0]], dtype=np.float64)


def positive_w(q_xyzw: np.ndarray) -> np.ndarray:
    """The (x, y, z, w) quaternion with w >= 0, the sign robosuite's ``mat2quat`` returns."""
    q = np.asarray(q_xyzw, dtype=np.float64)
    return -q if q[3] < 0 else q.copy()


def quat_xyzw_to_axis_angle(q_xyzw: np.ndarray) -> np.ndarray:
    """Axis-angle vector of an (x, y, z, w) quaternion by robosuite's ``quat2axisangle`` formula.

    ``w`` clipped to [-1, 1]; ``den = sqrt(1 - w^2)``; zero when ``den`` is (robosuite's
    ``math.isclose(den, 0.0)``, i.e. exactly) zero; else ``xyz * 2 acos(w) / den``. The sign of the
    quaternion is kept as given (no ``w >= 0``), so the angle is in [0, 2 pi] and a half turn
    (``w`` near 0) stays continuous as ``w`` changes sign: this is what openpi's LIBERO client
    computes from ``robot0_eef_quat``. The input is not modified (robosuite's clips it in place).
    """
    q = np.asarray(q_xyzw, dtype=np.float64)
    if q.shape != (4,):
        raise ValueError(f"an (x, y, z, w) quaternion has shape (4,), got {q.shape}")
    w = min(1.0, max(-1.0, float(q[3])))
    den = math.sqrt(1.0 - w * w)
    if math.isclose(den, 0.0):
        return np.zeros(3)
    return q[:3] * 2.0 * math.acos(w) / den


def segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance from the point ``p`` to the segment from ``a`` to ``b``."""
    ab = b - a
    t = 0.0 if not ab.any() else float(np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


def rot_z(a: float) -> np.ndarray:
    """Rotation matrix about +z by ``a`` radians."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def mat_to_axis_angle(r: np.ndarray) -> np.ndarray:
    """Axis-angle vector (axis * angle, angle in [0, pi]) of a rotation matrix."""
    angle = math.acos(max(-1.0, min(1.0, (np.trace(r) - 1) / 2)))
    if angle < 1e-6:
        return np.zeros(3)
    if angle > math.pi - 1e-6:  # half turn: axis from the diagonal
        axis = np.sqrt(np.maximum((np.diag(r) + 1) / 2, 0.0))
        i = int(np.argmax(axis))
        axis[(i + 1) % 3] = math.copysign(axis[(i + 1) % 3], r[i, (i + 1) % 3])
        axis[(i + 2) % 3] = math.copysign(axis[(i + 2) % 3], r[i, (i + 2) % 3])
        return axis / np.linalg.norm(axis) * angle
    axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / (2 * math.sin(angle))
    return axis * angle


def wrap_half_pi(a: float) -> float:
    """Wrap an angle to (-pi/2, pi/2]: a parallel gripper is symmetric under a half turn."""
    while a > math.pi / 2:
        a -= math.pi
    while a <= -math.pi / 2:
        a += math.pi
    return a


def rotation_angle(r: np.ndarray) -> float:
    """Rotation angle of a rotation matrix."""
    return math.acos(max(-1.0, min(1.0, (float(np.trace(r)) - 1.0) / 2.0)))


# ---------------------------------------------------------------- pinhole cameras

DEPTH_RANGE = (0.05, 10.0)  # metres: valid depths for the scene-flow mask


def intrinsics(fovy_deg: float, height: int, width: int) -> np.ndarray:
    """The pinhole matrix of a MuJoCo camera (vertical field of view ``fovy``, square pixels)."""
    f = 0.5 * height / np.tan(np.deg2rad(fovy_deg) / 2)
    return np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])


DEMO_ORIENTATIONS = ("raw", "rot180")  # how demo files may store images (their image_orientation)


def raw_view(images: np.ndarray, orientation: str) -> np.ndarray:
    """``(T, H, W, ...)`` demo images or maps of ``orientation`` (a file's ``image_orientation``) in
    robosuite's raw orientation (bottom row first), the one the native model and the sidecars work in."""
    if orientation == "raw":
        return images
    if orientation == "rot180":
        return np.ascontiguousarray(images[:, ::-1, ::-1])
    raise ValueError(f"unknown demo image orientation {orientation!r}; valid: {', '.join(DEMO_ORIENTATIONS)}")


MUJOCO_TO_OPENCV = np.diag([1.0, -1.0, -1.0])  # MuJoCo cameras look down -z with y up


def camera_to_world(xpos: np.ndarray, xmat: np.ndarray) -> np.ndarray:
    """A MuJoCo camera's pose (``cam_xpos``, ``cam_xmat``) as a 4 x 4 camera-to-world matrix with
    OpenCV axes (x right, y down, z ahead: the upright image's)."""
    pose = np.eye(4)
    pose[:3, :3] = np.asarray(xmat, dtype=np.float64).reshape(3, 3) @ MUJOCO_TO_OPENCV
    pose[:3, 3] = xpos
    return pose


def backproject(depth: np.ndarray, K: np.ndarray, u: np.ndarray | None = None,
                v: np.ndarray | None = None) -> np.ndarray:
    """Camera-frame points (x right, y down, z forward) of depths at pixels ``(u, v)``
    (default: every pixel), ``(..., 3)``."""
    d = depth[..., 0] if depth.ndim == 3 else depth
    if u is None or v is None:
        v, u = np.mgrid[0:d.shape[0], 0:d.shape[1]].astype(np.float64)
    z = np.asarray(d, dtype=np.float64)
    x = (u - K[0, 2]) / K[0, 0] * z
    y = (v - K[1, 2]) / K[1, 1] * z
    return np.stack([x, y, z], axis=-1)


def bilinear(img: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``img`` (H, W) sampled at real pixel coordinates (clamped inside; callers mask outside)."""
    h, w = img.shape
    u = np.clip(u, 0, w - 1)
    v = np.clip(v, 0, h - 1)
    u0, v0 = np.floor(u).astype(int), np.floor(v).astype(int)
    u1, v1 = np.minimum(u0 + 1, w - 1), np.minimum(v0 + 1, h - 1)
    a, b = u - u0, v - v0
    return ((1 - a) * (1 - b) * img[v0, u0] + a * (1 - b) * img[v0, u1] + (1 - a) * b * img[v1, u0]
            + a * b * img[v1, u1])
