"""A differentiable 3D Gaussian renderer (RGB, depth, alpha) in pure PyTorch, for the CPU.

Each Gaussian has a world-space centre, a rotation (unit quaternion ``w x y z``), per-axis scales,
an opacity and a colour. Rendering follows 3D Gaussian splatting: centres go to the camera frame
(OpenCV axes: x right, y down, z forward), each covariance ``R S S^T R^T`` is projected with the
perspective Jacobian (EWA), a small low-pass term keeps every footprint at least a pixel wide,
and the Gaussians are alpha-composited front to back:

    C(p) = sum_i c_i a_i(p) T_i(p),   T_i = prod_{j < i} (1 - a_j(p)),   a_i(p) = o_i exp(-d^T S2^-1 d / 2)

Depth is composited the same way (``sum z_i a_i T_i``); ``depth / alpha`` is the expected depth
of what the pixel sees. The computation is dense (every pixel against every Gaussian), which is
exact and differentiable everywhere except where two centres swap depth order; it suits the
small images and Gaussian counts of CPU training. :func:`render` uses ``gsplat`` instead when it
and a CUDA device are available and the inputs live there.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

LOW_PASS = 0.3  # pixels^2 added to every projected covariance (as 3DGS)
MAX_ALPHA = 0.99
NEAR = 0.01


@dataclass
class Camera:
    """A pinhole camera: ``K`` (3, 3), ``world_to_cam`` (4, 4, OpenCV axes), image size."""

    K: torch.Tensor
    world_to_cam: torch.Tensor
    height: int
    width: int


def quat_to_rotmat(q: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (N, 3, 3) of quaternions (N, 4) ``w x y z`` (normalised here)."""
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    w, x, y, z = q.unbind(-1)
    return torch.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ], dim=-1).reshape(*q.shape[:-1], 3, 3)


def project(means: torch.Tensor, quats: torch.Tensor, scales: torch.Tensor, cam: Camera
            ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Image-plane centres (N, 2), inverse 2D covariances (N, 2, 2) and depths (N,)."""
    R, t = cam.world_to_cam[:3, :3], cam.world_to_cam[:3, 3]
    pc = means @ R.T + t
    z = pc[:, 2].clamp_min(NEAR)
    fx, fy, cx, cy = cam.K[0, 0], cam.K[1, 1], cam.K[0, 2], cam.K[1, 2]
    mu = torch.stack([fx * pc[:, 0] / z + cx, fy * pc[:, 1] / z + cy], dim=-1)
    rot = quat_to_rotmat(quats)
    m = rot * scales[:, None, :]  # R S
    cov_world = m @ m.transpose(1, 2)
    cov_cam = R @ cov_world @ R.T
    zeros = torch.zeros_like(z)
    J = torch.stack([torch.stack([fx / z, zeros, -fx * pc[:, 0] / z**2], -1),
                     torch.stack([zeros, fy / z, -fy * pc[:, 1] / z**2], -1)], dim=1)  # (N, 2, 3)
    cov2 = J @ cov_cam @ J.transpose(1, 2) + LOW_PASS * torch.eye(2, dtype=means.dtype, device=means.device)
    a, b, c = cov2[:, 0, 0], cov2[:, 0, 1], cov2[:, 1, 1]
    det = (a * c - b * b).clamp_min(1e-12)
    inv = torch.stack([torch.stack([c, -b], -1), torch.stack([-b, a], -1)], dim=1) / det[:, None, None]
    return mu, inv, pc[:, 2]


def render_dense(means: torch.Tensor, quats: torch.Tensor, scales: torch.Tensor, opacities: torch.Tensor,
                 colors: torch.Tensor, cam: Camera) -> dict[str, torch.Tensor]:
    """``rgb`` (H, W, C), ``depth`` (H, W) composited depth, ``alpha`` (H, W) accumulated opacity."""
    mu, inv, z = project(means, quats, scales, cam)
    keep = z > NEAR
    order = torch.argsort(torch.where(keep, z, torch.full_like(z, float("inf"))))
    order = order[keep[order]]
    mu, inv, z, o, col = mu[order], inv[order], z[order], opacities[order], colors[order]
    ys = torch.arange(cam.height, dtype=means.dtype, device=means.device)
    xs = torch.arange(cam.width, dtype=means.dtype, device=means.device)
    py, px = torch.meshgrid(ys, xs, indexing="ij")
    d = torch.stack([px, py], dim=-1).reshape(-1, 1, 2) - mu[None]  # (P, N, 2)
    power = -0.5 * (d[..., 0] ** 2 * inv[:, 0, 0] + 2 * d[..., 0] * d[..., 1] * inv[:, 0, 1]
                    + d[..., 1] ** 2 * inv[:, 1, 1])
    alpha = (o[None] * torch.exp(power)).clamp(max=MAX_ALPHA)  # (P, N)
    trans = torch.cumprod(torch.cat([torch.ones_like(alpha[:, :1]), 1 - alpha[:, :-1]], dim=1), dim=1)
    w = alpha * trans
    h, wd = cam.height, cam.width
    return {"rgb": (w @ col).reshape(h, wd, -1), "depth": (w @ z).reshape(h, wd),
            "alpha": w.sum(dim=1).reshape(h, wd)}


def render(means: torch.Tensor, quats: torch.Tensor, scales: torch.Tensor, opacities: torch.Tensor,
           colors: torch.Tensor, cam: Camera) -> dict[str, torch.Tensor]:
    """Render with gsplat on CUDA when available, else :func:`render_dense` (same outputs)."""
    if means.is_cuda:
        try:
            import gsplat  # noqa: F401
        except ImportError:
            pass
        else:
            return _render_gsplat(means, quats, scales, opacities, colors, cam)
    return render_dense(means, quats, scales, opacities, colors, cam)


def _render_gsplat(means: torch.Tensor, quats: torch.Tensor, scales: torch.Tensor, opacities: torch.Tensor,
                   colors: torch.Tensor, cam: Camera) -> dict[str, torch.Tensor]:  # pragma: no cover - CUDA only
    from gsplat import rasterization

    out, alpha, _ = rasterization(means, quats, scales, opacities, colors, cam.world_to_cam[None], cam.K[None],
                                  cam.width, cam.height, render_mode="RGB+ED")
    a = alpha[0, ..., 0]
    return {"rgb": out[0, ..., :-1], "depth": out[0, ..., -1] * a, "alpha": a}  # ED is normalised by alpha
