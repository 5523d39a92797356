"""The GaussianDream queries and the Temporal Gaussian Evolution (TGE) module.

G x G learnable queries at the prefix width are projected to the temporal width and joined to
each frame's patch tokens. Each of the L blocks runs self-attention over the joint query+patch
tokens within a frame, then temporal attention over the same token slot across the frames, then
an MLP. The latest frame's query outputs, projected back to the prefix width, form Z.
"""

from __future__ import annotations

import torch
from torch import nn

from gdbench.models.gaussiandream.config import GDConfig


class TGEBlock(nn.Module):
    def __init__(self, width: int, heads: int, mlp_ratio: int) -> None:
        super().__init__()
        self.norm1, self.norm2, self.norm3 = nn.LayerNorm(width), nn.LayerNorm(width), nn.LayerNorm(width)
        self.frame_attn = nn.MultiheadAttention(width, heads, batch_first=True)
        self.time_attn = nn.MultiheadAttention(width, heads, batch_first=True)
        self.mlp = nn.Sequential(nn.Linear(width, mlp_ratio * width), nn.GELU(), nn.Linear(mlp_ratio * width, width))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x: (B, T, N, D) tokens of T frames."""
        b, t, n, d = x.shape
        f = x.reshape(b * t, n, d)
        h = self.norm1(f)
        f = f + self.frame_attn(h, h, h, need_weights=False)[0]  # within each frame
        s = f.reshape(b, t, n, d).transpose(1, 2).reshape(b * n, t, d)
        h = self.norm2(s)
        s = s + self.time_attn(h, h, h, need_weights=False)[0]  # each token slot across frames
        x = s.reshape(b, n, t, d).transpose(1, 2)
        return x + self.mlp(self.norm3(x))


class TemporalGaussianEvolution(nn.Module):
    """(B, T, G*G, D) patch tokens -> Z (B, G*G, P) from the latest frame's query outputs."""

    def __init__(self, cfg: GDConfig) -> None:
        super().__init__()
        g2 = cfg.grid * cfg.grid
        self.queries = nn.Parameter(torch.randn(g2, cfg.prefix_width) * 0.02)
        self.down = nn.Linear(cfg.prefix_width, cfg.temporal_width)
        self.frame_pos = nn.Parameter(torch.zeros(cfg.frames, 1, cfg.temporal_width))
        self.blocks = nn.ModuleList(TGEBlock(cfg.temporal_width, cfg.heads, cfg.mlp_ratio) for _ in range(cfg.layers))
        self.norm = nn.LayerNorm(cfg.temporal_width)
        self.up = nn.Linear(cfg.temporal_width, cfg.prefix_width)
        self.g2 = g2

    def forward(self, patches: torch.Tensor) -> torch.Tensor:
        b, t = patches.shape[:2]
        q = self.down(self.queries).expand(b, t, -1, -1)
        x = torch.cat([q, patches], dim=2) + self.frame_pos[:t]
        for blk in self.blocks:
            x = blk(x)
        return self.up(self.norm(x[:, -1, : self.g2]))
