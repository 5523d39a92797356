"""The policy: a multimodal prefix (images, instruction bytes, state, and GaussianDream's Z) and a
flow-matching action expert predicting a chunk of actions (pi0-style).

Training minimises ``|| v(tau * eps + (1 - tau) * a, c, tau) - (eps - a) ||^2`` with ``eps ~ N(0, I)``
and ``tau`` from pi0's Beta(1.5, 1) schedule; inference integrates the velocity with Euler steps
from pure noise at ``tau = 1`` to the actions at ``tau = 0``. With ``use_prefix = False`` the same
network without Z is the "base" policy; with ``use_images = False`` neither the encoder nor image
tokens exist (the "blind" floor: instruction and state only). The Gaussian decoder is not part of this module: at
inference only the prefix conditions the actions.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from gdbench.models.gaussiandream.config import GDConfig
from gdbench.models.gaussiandream.encoder import FrameEncoder
from gdbench.models.gaussiandream.temporal import TemporalGaussianEvolution

PAD = 256  # byte tokens 0..255, then padding


def tokenize(prompts: list[str], length: int) -> torch.Tensor:
    """UTF-8 bytes of each prompt, truncated or padded to ``length`` (no vocabulary to download)."""
    out = torch.full((len(prompts), length), PAD, dtype=torch.long)
    for i, p in enumerate(prompts):
        b = list(p.encode("utf-8"))[:length]
        out[i, : len(b)] = torch.tensor(b, dtype=torch.long)
    return out


def time_embedding(tau: torch.Tensor, width: int) -> torch.Tensor:
    half = width // 2
    freqs = torch.exp(-math.log(10000.0) * torch.arange(half, dtype=tau.dtype, device=tau.device) / half)
    angles = tau[:, None] * 1000.0 * freqs[None]
    return torch.cat([angles.sin(), angles.cos()], dim=-1)


class GaussianDreamPolicyNet(nn.Module):
    """Encoder + (TGE -> Z) + prefix transformer + flow-matching action expert."""

    def __init__(self, cfg: GDConfig) -> None:
        super().__init__()
        self.cfg = cfg
        p, e = cfg.prefix_width, cfg.expert_width
        self.encoder = FrameEncoder(cfg) if cfg.use_images else None
        self.tge = TemporalGaussianEvolution(cfg) if cfg.use_prefix else None
        self.image_proj = nn.Linear(cfg.temporal_width, p) if cfg.use_images else None
        self.wrist_proj = nn.Linear(cfg.temporal_width, p) if cfg.use_images else None
        self.text = nn.Embedding(PAD + 1, p)
        self.text_pos = nn.Parameter(torch.zeros(cfg.prompt_tokens, p))
        self.state_proj = nn.Linear(cfg.state_dim, p)
        self.kind = nn.Parameter(torch.zeros(5, p))  # segment embeddings: image, wrist, text, state, Z
        layer = nn.TransformerEncoderLayer(p, cfg.heads, cfg.mlp_ratio * p, dropout=0.0, batch_first=True,
                                           norm_first=True, activation="gelu")
        self.prefix = nn.TransformerEncoder(layer, cfg.expert_layers, enable_nested_tensor=False)
        self.prefix_to_expert = nn.Linear(p, e)
        self.action_in = nn.Linear(cfg.action_dim, e)
        self.action_pos = nn.Parameter(torch.zeros(cfg.chunk, e))
        self.time_mlp = nn.Sequential(nn.Linear(e, e), nn.GELU(), nn.Linear(e, e))
        dec = nn.TransformerDecoderLayer(e, cfg.heads, cfg.mlp_ratio * e, dropout=0.0, batch_first=True,
                                         norm_first=True, activation="gelu")
        self.expert = nn.TransformerDecoder(dec, cfg.expert_layers)
        self.action_out = nn.Linear(e, cfg.action_dim)
        for prm in (self.text_pos, self.kind, self.action_pos):
            nn.init.normal_(prm, std=0.02)

    # ------------------------------------------------------------------ the prefix
    def encode(self, frames: torch.Tensor, wrist: torch.Tensor, state: torch.Tensor, prompt: torch.Tensor
               ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """Prefix tokens (B, L, P), their padding mask (B, L) and Z (B, G*G, P) or None.

        ``frames`` (B, T, 3, H, W) the agent-view history oldest first, ``wrist`` (B, 3, H, W),
        ``state`` (B, state_dim), ``prompt`` (B, prompt_tokens) byte tokens. Without images (the blind
        floor) the frames are not read and the prefix is the instruction and the state."""
        dev = state.device
        parts = [self.text(prompt) + self.text_pos + self.kind[2], self.state_proj(state)[:, None] + self.kind[3]]
        pad = [prompt == PAD, torch.zeros(state.shape[0], 1, dtype=torch.bool, device=dev)]
        z = None
        if self.encoder is not None and self.image_proj is not None and self.wrist_proj is not None:
            # (B, T, G2, D); without the TGE only the latest frame is read, so only it is encoded
            patches = self.encoder(frames if self.tge is not None else frames[:, -1:])
            wrist_tokens = self.encoder(wrist[:, None])[:, 0]
            images = [self.image_proj(patches[:, -1]) + self.kind[0], self.wrist_proj(wrist_tokens) + self.kind[1]]
            parts = images + parts
            pad = [torch.zeros(x.shape[:2], dtype=torch.bool, device=dev) for x in images] + pad
            if self.tge is not None:
                z = self.tge(patches)
                parts.append(z + self.kind[4])
                pad.append(torch.zeros(z.shape[:2], dtype=torch.bool, device=dev))
        tokens, mask = torch.cat(parts, dim=1), torch.cat(pad, dim=1)
        out = self.prefix(tokens, src_key_padding_mask=mask)
        if z is not None:
            z = out[:, -z.shape[1]:]  # the Z segment after the prefix transformer (what the decoder reads)
        return out, mask, z

    # ------------------------------------------------------------------ flow matching
    def velocity(self, x: torch.Tensor, tau: torch.Tensor, prefix: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        h = self.action_in(x) + self.action_pos + self.time_mlp(time_embedding(tau, self.cfg.expert_width))[:, None]
        h = self.expert(h, self.prefix_to_expert(prefix), memory_key_padding_mask=mask)
        return self.action_out(h)

    @staticmethod
    def sample_tau(n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """pi0's flow-matching times: Beta(1.5, 1) scaled to [0.001, 1]."""
        u = torch.rand(n, generator=generator)
        beta = u ** (1 / 1.5)  # inverse CDF of Beta(1.5, 1): F(x) = x^1.5
        return 0.999 * beta + 0.001

    def action_loss(self, actions: torch.Tensor, prefix: torch.Tensor, mask: torch.Tensor,
                    generator: torch.Generator | None = None) -> torch.Tensor:
        eps = torch.randn(actions.shape, generator=generator).to(actions)
        tau = self.sample_tau(actions.shape[0], generator).to(actions)
        x = tau[:, None, None] * eps + (1 - tau[:, None, None]) * actions
        return ((self.velocity(x, tau, prefix, mask) - (eps - actions)) ** 2).mean()

    @torch.no_grad()
    def sample(self, prefix: torch.Tensor, mask: torch.Tensor, generator: torch.Generator | None = None,
               noise: torch.Tensor | None = None) -> torch.Tensor:
        """Euler integration from noise (tau = 1) to an action chunk (tau = 0): (B, chunk, action_dim).
        ``noise`` (B, chunk, action_dim) the starting point, else drawn from ``generator``."""
        b = prefix.shape[0]
        x = noise.to(prefix) if noise is not None else torch.randn(
            (b, self.cfg.chunk, self.cfg.action_dim), generator=generator).to(prefix)
        steps = self.cfg.denoise_steps
        for i in range(steps):
            tau = torch.full((b,), 1.0 - i / steps, dtype=prefix.dtype, device=prefix.device)
            x = x - (1.0 / steps) * self.velocity(x, tau, prefix, mask)
        return x
