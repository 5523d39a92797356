"""The differentiable Gaussian renderer: gradients against finite differences, the depth of
rendered planes against the analytic value, front-to-back compositing."""

from __future__ import annotations

import math

import pytest
import torch

from gdbench.models.gaussiandream.decoder import unproject
from gdbench.models.gaussiandream.renderer import Camera, quat_to_rotmat, render_dense, render_pixel_aligned

torch.manual_seed(0)


def camera(h: int, w: int, f: float, dtype=torch.float64) -> Camera:
    K = torch.tensor([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1]], dtype=dtype)
    return Camera(K, torch.eye(4, dtype=dtype), h, w)


def test_quaternions_give_rotations() -> None:
    q = torch.randn(5, 4, dtype=torch.float64)
    R = quat_to_rotmat(q)
    torch.testing.assert_close(R @ R.transpose(1, 2), torch.eye(3, dtype=torch.float64).expand(5, 3, 3))
    assert torch.allclose(torch.linalg.det(R), torch.ones(5, dtype=torch.float64))
    half = math.pi / 4  # 90 degrees about z
    Rz = quat_to_rotmat(torch.tensor([[math.cos(half), 0, 0, math.sin(half)]], dtype=torch.float64))[0]
    torch.testing.assert_close(Rz @ torch.tensor([1.0, 0, 0], dtype=torch.float64),
                               torch.tensor([0.0, 1, 0], dtype=torch.float64))


def test_gradients_match_finite_differences() -> None:
    cam = camera(5, 6, 6.0)
    means = torch.tensor([[0.05, 0.02, 1.0], [-0.1, 0.05, 1.3], [0.08, -0.06, 1.6]], dtype=torch.float64,
                         requires_grad=True)
    quats = torch.randn(3, 4, dtype=torch.float64, requires_grad=True)
    scales = torch.tensor([[0.08, 0.05, 0.04], [0.1, 0.07, 0.05], [0.06, 0.09, 0.05]], dtype=torch.float64,
                          requires_grad=True)
    opac = torch.tensor([0.7, 0.5, 0.8], dtype=torch.float64, requires_grad=True)
    cols = torch.rand(3, 3, dtype=torch.float64, requires_grad=True)

    def f(m, q, s, o, c):
        out = render_dense(m, q, s, o, c, cam)
        return out["rgb"], out["depth"], out["alpha"]

    assert torch.autograd.gradcheck(f, (means, quats, scales, opac, cols), eps=1e-6, atol=1e-5)


def _plane(z_of, n: int = 40, extent: float = 1.2, slope: float = 0.0, size: float = 1.0) -> tuple[torch.Tensor, ...]:
    """Flat Gaussians tiling a plane ``z = z_of(x, y)``, each turned into the plane (``slope`` dz/dx)."""
    xs = torch.linspace(-extent, extent, n, dtype=torch.float64)
    gx, gy = torch.meshgrid(xs, xs, indexing="xy")
    gz = z_of(gx, gy)
    means = torch.stack([gx.reshape(-1), gy.reshape(-1), gz.reshape(-1)], -1)
    step = float(xs[1] - xs[0])
    scales = torch.tensor([size * step, size * step, 1e-3], dtype=torch.float64).expand(len(means), 3).clone()
    half = -math.atan(slope) / 2  # about y: tilts the disk's x axis up by the slope
    quats = torch.tensor([math.cos(half), 0, math.sin(half), 0], dtype=torch.float64).expand(len(means), 4).clone()
    return means, quats, scales, torch.full((len(means),), 0.95, dtype=torch.float64), torch.ones(len(means), 3,
                                                                                                  dtype=torch.float64)


def test_fronto_parallel_plane_depth() -> None:
    cam = camera(24, 24, 20.0)
    out = render_dense(*_plane(lambda x, y: torch.full_like(x, 2.0)), cam)
    inner = (slice(4, -4), slice(4, -4))
    assert out["alpha"][inner].min() > 0.99
    depth = out["depth"][inner] / out["alpha"][inner]
    torch.testing.assert_close(depth, torch.full_like(depth, 2.0), atol=1e-6, rtol=0)


def test_tilted_plane_depth_along_the_rays() -> None:
    """The plane z = 2 + 0.3 x seen by pixel (u, v): the ray (a, b, 1) t meets it at
    t = 2 / (1 - 0.3 a) with a = (u - cx) / f, so the depth is z = t."""
    h = w = 24
    f = 60.0
    cam = camera(h, w, f)
    # footprints of about 1.5 pixels (wider ones let the front-most centres weigh more: a bias
    # of the splatting model, not of this renderer)
    out = render_dense(*_plane(lambda x, y: 2.0 + 0.3 * x, n=60, extent=0.8, slope=0.3, size=0.6), cam)
    _, u = torch.meshgrid(torch.arange(h, dtype=torch.float64), torch.arange(w, dtype=torch.float64), indexing="ij")
    a = (u - (w - 1) / 2) / f
    expected = 2.0 / (1 - 0.3 * a)
    inner = (slice(4, -4), slice(4, -4))
    assert out["alpha"][inner].min() > 0.99
    got = out["depth"][inner] / out["alpha"][inner]
    assert (got - expected[inner]).abs().max() < 0.01 * 2.0  # within 1% of the depth


def test_front_gaussian_hides_the_back_one() -> None:
    cam = camera(9, 9, 8.0)
    means = torch.tensor([[0.0, 0.0, 3.0], [0.0, 0.0, 1.0]], dtype=torch.float64)  # listed back to front
    quats = torch.tensor([[1.0, 0, 0, 0]] * 2, dtype=torch.float64)
    scales = torch.full((2, 3), 0.5, dtype=torch.float64)
    colors = torch.tensor([[0.0, 0, 1], [1.0, 0, 0]], dtype=torch.float64)  # back blue, front red
    out = render_dense(means, quats, scales, torch.tensor([0.99, 0.99], dtype=torch.float64), colors, cam)
    centre = out["rgb"][4, 4]
    assert centre[0] > 0.95 and centre[2] < 0.05
    assert out["depth"][4, 4] / out["alpha"][4, 4] == pytest.approx(1.0, abs=0.05)


def test_pixel_aligned_window_render_equals_the_dense_render() -> None:
    """Gaussians born on their pixels' rays (as the decoder's), small and slightly moved: the
    windowed render equals the dense one (every footprint inside the window), and gradients flow."""
    torch.manual_seed(0)
    b, s = 2, 12
    K = torch.tensor([[16.0, 0, 5.5], [0, 16.0, 5.5], [0, 0, 1]]).expand(b, 3, 3)
    depth = 1.5 + 0.3 * torch.rand(b, 1, s, s)
    centres = unproject(depth, K, s).reshape(b, s, s, 3).permute(0, 3, 1, 2) + 0.005 * torch.randn(b, 3, s, s)
    centres.requires_grad_(True)
    quats, scales = torch.randn(b, 4, s, s), torch.rand(b, 3, s, s) * 0.02 + 0.01
    opac, colours = torch.rand(b, 1, s, s) * 0.9, torch.rand(b, 3, s, s)
    out = render_pixel_aligned(centres, quats, scales, opac, colours, K, radius=4)
    for i in range(b):
        flat = [x[i].reshape(x.shape[1], -1).T for x in (centres, quats, scales, opac, colours)]
        ref = render_dense(flat[0], flat[1], flat[2], flat[3][:, 0], flat[4], Camera(K[i], torch.eye(4), s, s))
        torch.testing.assert_close(out["rgb"][i], ref["rgb"].permute(2, 0, 1), atol=1e-5, rtol=0)
        torch.testing.assert_close(out["depth"][i], ref["depth"], atol=1e-5, rtol=0)
        torch.testing.assert_close(out["alpha"][i], ref["alpha"], atol=1e-5, rtol=0)
    out["depth"].sum().backward()
    assert centres.grad is not None and torch.isfinite(centres.grad).all() and centres.grad.abs().sum() > 0
    # a window too small to hold the footprints is what it says: it loses coverage
    small = render_pixel_aligned(centres.detach(), quats, scales * 8, opac, colours, K, radius=0)
    big = render_pixel_aligned(centres.detach(), quats, scales * 8, opac, colours, K, radius=4)
    assert (small["alpha"] < big["alpha"] - 1e-3).any()
