"""GaussianDream's training objective (paper section 3.3, appendix D) and its ablation switches.

``L_GD = L_cur + L_fut``:

- ``L_cur = l_d L_depth(current) + l_r L_render(current)``: the decoder's current Gaussians
  (depth unprojected to centres with the intrinsics) rendered and compared with the frame and its
  depth target (L1);
- ``L_fut = sum_D w_D (l_d' L_depth(D) + l_r' L_render(D) + l_f L_flow(D))``: the centres moved
  by the velocity head for horizon ``D`` (other attributes copied), rendered against frame
  ``t + D`` and its depth, and ``L_flow(D) = sum_i M_i |dx_i - F3D_i|_1 / (sum_i M_i + eps)``.

Switches (the paper's ablation rows): ``current`` (L_cur), ``future`` (L_fut), ``render``
(through the differentiable renderer; without it the colour is compared per pixel on the
decoder's appearance map, computed without the frame skip so that it comes from Z, and nothing
is rendered: row A's supervision, argued in :mod:`.train`), ``depth`` (the depth terms: the depth head's
map against the target, plus the rendered depth when rendering). Future depth and colour need
the renderer; without it the future terms are the flow alone.

To fit a CPU, the decoder's S x S maps are pooled to the render size before rendering, each pixel
composites the Gaussians within a small window (:func:`render_pixel_aligned`), and the rendered
future terms use one horizon per sample drawn with probability proportional to ``w_D`` among the
active, in-demo horizons (an unbiased estimate of the weighted sum; the flow term sums all).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from gdbench.models.gaussiandream.decoder import unproject
from gdbench.models.gaussiandream.renderer import render_pixel_aligned

FLOW_UNIT = 0.01  # flow errors in centimetres, so l_f = 1 weighs them like depth in metres x 100


@dataclass(frozen=True)
class Switches:
    current: bool = True
    future: bool = True
    render: bool = True
    depth: bool = True

    @property
    def any(self) -> bool:
        return self.current or self.future


@dataclass(frozen=True)
class LossWeights:
    depth: float = 1.0  # l_d
    render: float = 1.0  # l_r
    depth_future: float = 0.5  # l_d'
    render_future: float = 0.5  # l_r'
    flow: float = 1.0  # l_f
    horizons: tuple[float, ...] = (1.0, 0.8, 0.6, 0.4, 0.2)  # w_D, D = 1 .. 5


def _pool(x: torch.Tensor, size: int) -> torch.Tensor:
    return x if x.shape[-1] == size else F.adaptive_avg_pool2d(x, size)


def render_maps(maps: dict[str, torch.Tensor], centres: torch.Tensor, K: torch.Tensor, size: int, radius: int
            ) -> dict[str, torch.Tensor]:
    quats = F.normalize(_pool(maps["quats"], size), dim=1)
    return render_pixel_aligned(_pool(centres, size), quats, _pool(maps["scales"], size),
                                _pool(maps["opacity"], size), _pool(maps["colour"], size), K, radius)


def _rendered_depth(out: dict[str, torch.Tensor]) -> torch.Tensor:
    return out["depth"] / out["alpha"].clamp_min(1e-3)


def gd_loss(maps: dict[str, torch.Tensor], batch: dict[str, torch.Tensor], K_map: torch.Tensor,
            K_render: torch.Tensor, sw: Switches, wts: LossWeights, active_horizons: int,
            generator: torch.Generator, radius: int = 2) -> tuple[torch.Tensor, dict[str, float]]:
    """The Gaussian objective of a batch: (loss, its logged terms).

    ``maps`` the decoder's output; ``batch``: ``rgb_r`` (B, 3, R, R) and ``depth_r`` (B, R, R) the
    current frame and depth at the render size, ``depth_m`` (B, M, M) at the map size,
    ``rgb_fut`` (B, H, 3, R, R), ``depth_fut`` (B, H, R, R), ``flow3d`` (B, H, 3, M, M),
    ``flow_mask`` (B, H, M, M), ``horizon_ok`` (B, H), all upright; ``K_map`` and ``K_render`` the
    intrinsics (3, 3) of the map and render grids."""
    b, _, m, _ = maps["depth"].shape
    r = batch["rgb_r"].shape[-1]
    terms: dict[str, torch.Tensor] = {}
    zero = maps["depth"].sum() * 0.0
    centres = unproject(maps["depth"], K_map.expand(b, 3, 3), m).reshape(b, m, m, 3).permute(0, 3, 1, 2)
    Kr = K_render.expand(b, 3, 3)
    if sw.current:
        if sw.render:
            cur = render_maps(maps, centres, Kr, r, radius)
            terms["render"] = wts.render * (cur["rgb"] - batch["rgb_r"]).abs().mean()
            if sw.depth:
                terms["depth"] = wts.depth * ((_rendered_depth(cur) - batch["depth_r"]).abs().mean()
                                              + (maps["depth"][:, 0] - batch["depth_m"]).abs().mean())
        else:
            rgb_m = F.interpolate(batch["rgb_r"], size=m, mode="bilinear", align_corners=False)
            terms["render"] = wts.render * (maps["colour"] - rgb_m).abs().mean()
            if sw.depth:
                terms["depth"] = wts.depth * (maps["depth"][:, 0] - batch["depth_m"]).abs().mean()
    if sw.future:
        hz = active_horizons
        w = torch.tensor(wts.horizons[:hz], dtype=centres.dtype, device=centres.device)
        ok = batch["horizon_ok"][:, :hz].to(centres.dtype)  # (B, hz)
        vel = maps["velocity"][:, :hz]  # (B, hz, 3, M, M)
        mask = batch["flow_mask"][:, :hz, None].to(centres.dtype)
        err = ((vel - batch["flow3d"][:, :hz]).abs() * mask).sum(dim=(2, 3, 4)) / (mask.sum(dim=(2, 3, 4)) + 1e-6)
        terms["flow"] = wts.flow * (err * ok * w).sum(1).mean() / FLOW_UNIT
        if sw.render:
            p = ok * w  # one horizon per sample, drawn by weight among the valid ones
            has = p.sum(1) > 0
            if has.any():
                rows = torch.nonzero(has)[:, 0]
                pick = torch.multinomial(p[rows].cpu(), 1, generator=generator)[:, 0].to(p.device)
                scale = p[rows].sum(1)  # unbiased for sum_D w_D (...)
                moved = centres[rows] + vel[rows, pick]
                sub = {k: v[rows] for k, v in maps.items()}
                fut = render_maps(sub, moved, Kr[rows], r, radius)
                rgb_t = batch["rgb_fut"][rows, pick]
                terms["render_future"] = wts.render_future * (
                    (fut["rgb"] - rgb_t).abs().mean(dim=(1, 2, 3)) * scale).sum() / b
                if sw.depth:
                    d_t = batch["depth_fut"][rows, pick]
                    terms["depth_future"] = wts.depth_future * (
                        (_rendered_depth(fut) - d_t).abs().mean(dim=(1, 2)) * scale).sum() / b
    total = sum(terms.values(), zero)
    return total, {k: float(v.detach()) for k, v in terms.items()}
