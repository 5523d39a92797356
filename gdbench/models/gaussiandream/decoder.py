"""The training-only Gaussian decoder: Z -> a pixel-aligned map -> current and future Gaussians.

Z (B, G*G, P) is reshaped to a G x G grid and upsampled by three transposed-conv blocks (kernel
4, stride 2, padding 1; channels lowering as the config says), each GroupNorm, GELU, a 3x3 conv
and a bilinear residual skip, then refined by DPT-style fusion (3x3 / 1x1 convs with residuals
from the intermediate resolutions). Heads on the 8G x 8G map:

- static: a 3x3 conv to 8 channels (rotation quaternion 4, log-scale 3, opacity logit 1);
- depth: two 3x3 conv + GroupNorm + GELU, then a 3x3 conv to 1 (softplus, metres);
- appearance: the RGB frame fused through a 7x7 conv, then a 3x3 conv to the colour channels
  (without a frame, the map's features alone: the colour then has to come from Z);
- velocity: a 3x3 projection plus a learnable horizon embedding, a residual block of two 3x3
  conv + GroupNorm, an output 3x3 conv + GroupNorm + GELU + 1x1 conv to 3 channels; tanh,
  scaled, times the horizon factor ``alpha_D = D / horizons``. It moves only the centres.

The depth map is unprojected with the intrinsics to the Gaussian centres (one per pixel).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from gdbench.models.gaussiandream.config import GDConfig


def _gn(c: int) -> nn.GroupNorm:
    return nn.GroupNorm(8 if c % 8 == 0 else 1, c)


class UpBlock(nn.Module):
    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        self.up = nn.ConvTranspose2d(cin, cout, 4, 2, 1)
        self.body = nn.Sequential(_gn(cout), nn.GELU(), nn.Conv2d(cout, cout, 3, 1, 1))
        self.skip = nn.Conv2d(cin, cout, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        skip = self.skip(F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=False))
        return self.body(self.up(x)) + skip


class Fusion(nn.Module):
    """DPT-style refinement: each intermediate map, resized to the output, joins through 1x1 convs."""

    def __init__(self, chans: tuple[int, ...], out: int) -> None:
        super().__init__()
        self.lateral = nn.ModuleList(nn.Conv2d(c, out, 1) for c in chans)
        self.refine = nn.Sequential(nn.Conv2d(out, out, 3, 1, 1), _gn(out), nn.GELU(), nn.Conv2d(out, out, 3, 1, 1))

    def forward(self, maps: list[torch.Tensor]) -> torch.Tensor:
        size = maps[-1].shape[-2:]
        x = sum(lat(F.interpolate(m, size=size, mode="bilinear", align_corners=False)) if m.shape[-2:] != size
                else lat(m) for lat, m in zip(self.lateral, maps, strict=True))
        return x + self.refine(x)


class GaussianDecoder(nn.Module):
    def __init__(self, cfg: GDConfig, colour_channels: int = 3) -> None:
        super().__init__()
        self.cfg = cfg
        c1, c2, c3 = cfg.decoder_channels
        self.inp = nn.Conv2d(cfg.prefix_width, c1, 1)
        self.ups = nn.ModuleList([UpBlock(c1, c1), UpBlock(c1, c2), UpBlock(c2, c3)])
        self.fusion = Fusion((c1, c1, c2, c3), c3)
        self.static = nn.Conv2d(c3, 8, 3, 1, 1)
        self.depth = nn.Sequential(nn.Conv2d(c3, c3, 3, 1, 1), _gn(c3), nn.GELU(), nn.Conv2d(c3, c3, 3, 1, 1), _gn(c3),
                                   nn.GELU(), nn.Conv2d(c3, 1, 3, 1, 1))
        self.rgb_in = nn.Conv2d(3, c3, 7, 1, 3)
        self.appearance = nn.Conv2d(2 * c3, colour_channels, 3, 1, 1)
        self.vel_proj = nn.Conv2d(c3, c3, 3, 1, 1)
        self.horizon = nn.Parameter(torch.zeros(cfg.horizons, c3, 1, 1))
        self.vel_res = nn.Sequential(nn.Conv2d(c3, c3, 3, 1, 1), _gn(c3), nn.GELU(), nn.Conv2d(c3, c3, 3, 1, 1), _gn(c3))
        self.vel_out = nn.Sequential(nn.Conv2d(c3, c3, 3, 1, 1), _gn(c3), nn.GELU(), nn.Conv2d(c3, 3, 1))
        nn.init.zeros_(self.vel_out[-1].weight)  # start from a still scene (most pixels do not move)
        nn.init.zeros_(self.vel_out[-1].bias)

    def feature_map(self, z: torch.Tensor) -> torch.Tensor:
        b, _, p = z.shape
        g = self.cfg.grid
        x = self.inp(z.transpose(1, 2).reshape(b, p, g, g))
        maps = [x]
        for up in self.ups:
            x = up(x)
            maps.append(x)
        return self.fusion(maps)

    def forward(self, z: torch.Tensor, rgb: torch.Tensor | None, horizons: int | None = None
                ) -> dict[str, torch.Tensor]:
        """``z`` (B, G*G, P), ``rgb`` (B, 3, H, W) the current frame (None: the appearance branch sees Z's
        map alone, its frame input zero) -> per-pixel Gaussian maps at 8G x 8G:
        quats (B, 4, S, S), scales (B, 3, S, S), opacity (B, 1, S, S), depth (B, 1, S, S), colour
        (B, C, S, S) and velocity (B, horizons, 3, S, S) in metres (only the first ``horizons``, when
        given: the curriculum's active ones)."""
        f = self.feature_map(z)
        s = f.shape[-1]
        geo = self.static(f)
        if rgb is None:
            frame = torch.zeros_like(f)
        else:
            frame = self.rgb_in(F.interpolate(rgb, size=(s, s), mode="bilinear", align_corners=False))
        colour = torch.sigmoid(self.appearance(torch.cat([f, frame], dim=1)))
        base = self.vel_proj(f)
        vel = []
        for d in range(self.cfg.horizons if horizons is None else min(horizons, self.cfg.horizons)):
            h = base + self.horizon[d]
            h = h + self.vel_res(h)
            alpha = (d + 1) / self.cfg.horizons
            vel.append(alpha * self.cfg.velocity_scale * torch.tanh(self.vel_out(h)))
        return {"quats": F.normalize(geo[:, :4], dim=1), "scales": torch.exp(geo[:, 4:7].clamp(-10, 3)) * 0.01,
                "opacity": torch.sigmoid(geo[:, 7:8]), "depth": F.softplus(self.depth(f)) + 1e-3, "colour": colour,
                "velocity": torch.stack(vel, dim=1)}


def unproject(depth: torch.Tensor, K: torch.Tensor, image_size: int) -> torch.Tensor:
    """Camera-frame centres (B, S*S, 3) of a depth map (B, 1, S, S) at ``image_size`` intrinsics ``K``
    (B, 3, 3), each map pixel at the centre of the image pixels it covers."""
    b, _, s, _ = depth.shape
    scale = image_size / s
    coords = (torch.arange(s, dtype=depth.dtype, device=depth.device) + 0.5) * scale - 0.5
    v, u = torch.meshgrid(coords, coords, indexing="ij")
    z = depth[:, 0]
    x = (u[None] - K[:, 0, 2, None, None]) / K[:, 0, 0, None, None] * z
    y = (v[None] - K[:, 1, 2, None, None]) / K[:, 1, 1, None, None] * z
    return torch.stack([x, y, z], dim=-1).reshape(b, s * s, 3)
