"""Frame encoder: multi-scale patch features of each context frame, pooled to a G x G grid and
projected to the temporal width (the role VGGT's feature taps play in the paper)."""

from __future__ import annotations

import torch
from torch import nn

from gdbench.models.gaussiandream.config import GDConfig


def conv_block(cin: int, cout: int, stride: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1), nn.GroupNorm(8 if cout % 8 == 0 else 1, cout), nn.GELU())


class FrameEncoder(nn.Module):
    """(B, T, 3, H, W) uint8-range floats in [0, 1] -> (B, T, G*G, D) patch tokens."""

    def __init__(self, cfg: GDConfig) -> None:
        super().__init__()
        c1, c2, c3 = cfg.encoder_channels
        self.stem = nn.Sequential(conv_block(3, c1 // 2, 2), conv_block(c1 // 2, c1, 2))  # stride 4
        self.down8 = conv_block(c1, c2, 2)
        self.down16 = conv_block(c2, c3, 2)
        self.pool = nn.AdaptiveAvgPool2d(cfg.grid)
        self.proj = nn.Linear(c1 + c2 + c3, cfg.temporal_width)
        self.pos = nn.Parameter(torch.zeros(cfg.grid * cfg.grid, cfg.temporal_width))
        nn.init.normal_(self.pos, std=0.02)

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        b, t = frames.shape[:2]
        x = frames.flatten(0, 1)
        f4 = self.stem(x)
        f8 = self.down8(f4)
        f16 = self.down16(f8)
        taps = torch.cat([self.pool(f4), self.pool(f8), self.pool(f16)], dim=1)  # (BT, C, G, G)
        tokens = self.proj(taps.flatten(2).transpose(1, 2)) + self.pos
        return tokens.reshape(b, t, -1, tokens.shape[-1])
