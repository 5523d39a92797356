"""Frame encoder: multi-scale patch features of each context frame, pooled to G*G tokens and
projected to the temporal width (the role VGGT's feature taps play in the paper).

Two poolings (``GDConfig.pool``): ``avg`` pools each tap (strides 4, 8, 16) to a G x G grid, one
token per cell, as the paper's 32 x 32 adaptive average pooling; ``spatial_softmax`` brings the
taps to stride 8 and computes G*G learned keypoints (Levine et al.'s spatial softmax): each a
softmax over the positions, giving the keypoint's expected image position (x, y in [-1, 1]) and the
features averaged under its attention, one token per keypoint. On a few hundred demos the
keypoints keep positions a coarse average grid blurs (where the gripper and the object are).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from gdbench.models.gaussiandream.config import GDConfig


def conv_block(cin: int, cout: int, stride: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1), nn.GroupNorm(8 if cout % 8 == 0 else 1, cout), nn.GELU())


class SpatialSoftmax(nn.Module):
    """(B, C, H, W) -> (B, K, C + 2): per keypoint the attention-averaged features and (x, y)."""

    def __init__(self, channels: int, keypoints: int) -> None:
        super().__init__()
        self.logits = nn.Conv2d(channels, keypoints, 1)
        self.log_temperature = nn.Parameter(torch.zeros(()))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[-2:]
        att = torch.softmax(self.logits(x).flatten(2) / self.log_temperature.exp(), dim=-1)  # (B, K, HW)
        ys = torch.linspace(-1.0, 1.0, h, dtype=x.dtype, device=x.device)
        xs = torch.linspace(-1.0, 1.0, w, dtype=x.dtype, device=x.device)
        yy, xx = torch.meshgrid(ys, xs, indexing="ij")
        coords = torch.stack([xx.flatten(), yy.flatten()], dim=-1)  # (HW, 2)
        return torch.cat([att @ x.flatten(2).transpose(1, 2), att @ coords], dim=-1)


class FrameEncoder(nn.Module):
    """(B, T, 3, H, W) uint8-range floats in [0, 1] -> (B, T, G*G, D) tokens."""

    def __init__(self, cfg: GDConfig) -> None:
        super().__init__()
        c1, c2, c3 = cfg.encoder_channels
        self.stem = nn.Sequential(conv_block(3, c1 // 2, 2), conv_block(c1 // 2, c1, 2))  # stride 4
        self.down8 = conv_block(c1, c2, 2)
        self.down16 = conv_block(c2, c3, 2)
        g2 = cfg.grid * cfg.grid
        self.keypoints = SpatialSoftmax(c1 + c2 + c3, g2) if cfg.pool == "spatial_softmax" else None
        self.pool = nn.AdaptiveAvgPool2d(cfg.grid)
        self.proj = nn.Linear(c1 + c2 + c3 + (2 if self.keypoints is not None else 0), cfg.temporal_width)
        self.pos = nn.Parameter(torch.zeros(g2, cfg.temporal_width))
        nn.init.normal_(self.pos, std=0.02)

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        b, t = frames.shape[:2]
        x = frames.flatten(0, 1)
        f4 = self.stem(x)
        f8 = self.down8(f4)
        f16 = self.down16(f8)
        if self.keypoints is None:
            taps = torch.cat([self.pool(f4), self.pool(f8), self.pool(f16)], dim=1)  # (BT, C, G, G)
            feats = taps.flatten(2).transpose(1, 2)
        else:
            size = f8.shape[-2:]
            taps = torch.cat([F.adaptive_avg_pool2d(f4, size), f8,
                              F.interpolate(f16, size=size, mode="bilinear", align_corners=False)], dim=1)
            feats = self.keypoints(taps)  # (BT, G*G, C + 2)
        tokens = self.proj(feats) + self.pos
        return tokens.reshape(b, t, -1, tokens.shape[-1])
