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


def _conic(x: torch.Tensor, y: torch.Tensor, z: torch.Tensor, fx: torch.Tensor, fy: torch.Tensor,
           cov_cam: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The inverse of each projected 2D covariance (EWA: ``J cov J^T`` plus the low-pass term) as
    its entries ``(inv00, inv01, inv11)``, for camera-frame centres ``x, y, z`` (N,) (``z`` already
    clamped to the near plane) and camera-frame covariances (N, 3, 3)."""
    zeros = torch.zeros_like(z)
    J = torch.stack([torch.stack([fx / z, zeros, -fx * x / z**2], -1),
                     torch.stack([zeros, fy / z, -fy * y / z**2], -1)], dim=1)  # (N, 2, 3)
    cov2 = J @ cov_cam @ J.transpose(1, 2) + LOW_PASS * torch.eye(2, dtype=z.dtype, device=z.device)
    a, b, c = cov2[:, 0, 0], cov2[:, 0, 1], cov2[:, 1, 1]
    det = (a * c - b * b).clamp_min(1e-12)
    return c / det, -b / det, a / det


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
    i00, i01, i11 = _conic(pc[:, 0], pc[:, 1], z, fx, fy, cov_cam)
    inv = torch.stack([torch.stack([i00, i01], -1), torch.stack([i01, i11], -1)], dim=1)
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


def render_pixel_aligned(means: torch.Tensor, quats: torch.Tensor, scales: torch.Tensor, opacities: torch.Tensor,
                         colors: torch.Tensor, K: torch.Tensor, radius: int = 3) -> dict[str, torch.Tensor]:
    """Render pixel-aligned Gaussian maps (one Gaussian born on each pixel's ray) into their own
    S x S image, each pixel compositing only the Gaussians born within ``radius`` map pixels of it.

    ``means`` (B, 3, S, S) camera-frame centres (OpenCV axes), ``quats`` (B, 4, S, S), ``scales``
    (B, 3, S, S), ``opacities`` (B, 1, S, S), ``colors`` (B, C, S, S), ``K`` (B, 3, 3) the S x S
    image's intrinsics -> ``rgb`` (B, C, S, S), ``depth`` (B, S, S) composited, ``alpha`` (B, S, S).
    The compositing is :func:`render_dense`'s, front to back per pixel; it equals the dense render
    whenever every footprint (and, for moved Gaussians, every displacement) stays inside the
    window, at a cost of ``(2 radius + 1)^2`` Gaussians per pixel instead of all ``S^2``: what lets
    the decoder's full-resolution maps be rendered every training step on a CPU.
    """
    import torch.nn.functional as F

    b, _, s, _ = means.shape
    x, y = means[:, 0], means[:, 1]
    z = means[:, 2].clamp_min(NEAR)
    fx, fy = K[:, 0, 0, None, None], K[:, 1, 1, None, None]
    cx, cy = K[:, 0, 2, None, None], K[:, 1, 2, None, None]
    mu_u, mu_v = fx * x / z + cx, fy * y / z + cy
    rot = quat_to_rotmat(quats.permute(0, 2, 3, 1).reshape(-1, 4))
    m = rot * scales.permute(0, 2, 3, 1).reshape(-1, 1, 3)
    cov = m @ m.transpose(1, 2)
    conic = _conic(x.reshape(-1), y.reshape(-1), z.reshape(-1), fx.expand(b, s, s).reshape(-1),
                   fy.expand(b, s, s).reshape(-1), cov)
    inv = torch.stack(conic, dim=1).reshape(b, s, s, 3).permute(0, 3, 1, 2)
    visible = (means[:, 2:3] > NEAR).to(means.dtype)
    nc = colors.shape[1]
    attrs = torch.cat([mu_u[:, None], mu_v[:, None], inv, means[:, 2:3], opacities * visible, colors], dim=1)
    k = 2 * radius + 1
    win = F.unfold(attrs, k, padding=radius).reshape(b, attrs.shape[1], k * k, s * s)  # zero opacity outside
    ys = torch.arange(s, dtype=means.dtype, device=means.device)
    py, px = torch.meshgrid(ys, ys, indexing="ij")
    wu, wv, ia, ib, ic, depth, op = win[:, :7].unbind(1)  # one backward for all (not a select each)
    du = px.reshape(1, 1, -1) - wu  # (B, k*k, P)
    dv = py.reshape(1, 1, -1) - wv
    power = -0.5 * (du * du * ia + 2 * du * dv * ib + dv * dv * ic)
    alpha = (op * torch.exp(power.clamp(max=0.0))).clamp(max=MAX_ALPHA)
    order = torch.argsort(torch.where(op > 0, depth, torch.full_like(depth, float("inf"))), dim=1)
    alpha, depth = torch.gather(alpha, 1, order), torch.gather(depth, 1, order)
    col = torch.gather(win[:, 7:], 2, order[:, None].expand(-1, nc, -1, -1))
    trans = torch.cumprod(torch.cat([torch.ones_like(alpha[:, :1]), 1 - alpha[:, :-1]], dim=1), dim=1)
    w = alpha * trans  # (B, k*k, P)
    return {"rgb": (w[:, None] * col).sum(2).reshape(b, nc, s, s), "depth": (w * depth).sum(1).reshape(b, s, s),
            "alpha": w.sum(1).reshape(b, s, s)}
