"""Every size of the native GaussianDream model is a field here; two presets.

``small`` trains on a 2-core CPU; ``paper`` has the paper's sizes (a 32 x 32 query grid at the
prefix width 2048 projected to the temporal width 512, 12 TGE blocks with 8 heads, decoder
channels 512 -> 256 -> 128). The encoder is trained from scratch (the paper taps VGGT, whose
weights are not reachable here).

``pool`` picks how each frame's features become its G*G visual tokens: ``avg`` pools every tap to
a G x G grid (the paper's adaptive average pooling); ``spatial_softmax`` gives G*G learned
keypoints, each an attention over the image's positions carrying its expected position and the
features there (a small-data recipe: a few precise positions rather than a coarse grid).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

POOLS = ("avg", "spatial_softmax")


@dataclass(frozen=True)
class GDConfig:
    image_size: int = 96  # square input frames (the convention's images, resized)
    history: tuple[int, ...] = (10, 5, 0)  # context frame offsets, oldest first
    grid: int = 6  # G: queries and pooled patches per side (paper 32; 96 px / stride 16 = 6)
    temporal_width: int = 96  # TGE width (paper 512)
    prefix_width: int = 128  # query / prefix width (paper 2048, the VLM's)
    layers: int = 2  # TGE blocks (paper 12)
    heads: int = 4  # (paper 8)
    mlp_ratio: int = 4
    encoder_channels: tuple[int, ...] = (32, 64, 96)  # feature taps at strides 4, 8, 16
    state_dim: int = 8
    action_dim: int = 7
    chunk: int = 10  # actions per chunk
    expert_width: int = 128  # the action expert (paper 1024)
    expert_layers: int = 2
    prompt_tokens: int = 48  # UTF-8 bytes of the instruction (a tokenizer that needs no download)
    decoder_channels: tuple[int, ...] = (48, 32, 24)  # after each upsampling block (paper 512, 256, 128)
    horizons: int = 5  # future horizons t+1 .. t+5
    velocity_scale: float = 0.1  # metres at the last horizon: tanh scale of the velocity head (2 cm per step)
    use_prefix: bool = True  # False: the base policy without Z (the pi0.5-style row)
    use_images: bool = True  # False: the blind floor (state + instruction only; no encoder, no image tokens)
    pool: str = "avg"  # visual tokens: "avg" (G x G average pooling) or "spatial_softmax" (G*G keypoints)
    denoise_steps: int = 10  # Euler steps at inference
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("image_size", "grid", "temporal_width", "prefix_width", "layers", "heads", "chunk",
                     "expert_width", "expert_layers", "prompt_tokens", "horizons", "denoise_steps"):
            v = getattr(self, name)
            if not isinstance(v, int) or v <= 0:
                raise ValueError(f"GDConfig.{name} must be a positive integer, got {v!r}")
        if self.temporal_width % self.heads or self.expert_width % self.heads:
            raise ValueError(f"temporal_width ({self.temporal_width}) and expert_width ({self.expert_width}) must "
                             f"be multiples of heads ({self.heads})")
        if len(self.decoder_channels) != 3 or len(self.encoder_channels) != 3:
            raise ValueError("encoder_channels and decoder_channels need three entries each")
        if self.pool not in POOLS:
            raise ValueError(f"GDConfig.pool must be one of {', '.join(POOLS)}, got {self.pool!r}")
        if self.use_prefix and not self.use_images:
            raise ValueError("GDConfig.use_prefix needs use_images: Z is computed from the frames' tokens")
        if self.image_size % 16:
            raise ValueError(f"image_size must be a multiple of 16, got {self.image_size}")

    @property
    def frames(self) -> int:
        return len(self.history)

    @property
    def map_size(self) -> int:
        """Side of the decoder's output map (the grid upsampled three times by 2)."""
        return self.grid * 8

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> GDConfig:
        d = dict(d)
        for k in ("history", "encoder_channels", "decoder_channels"):
            if k in d:
                d[k] = tuple(d[k])
        return cls(**d)

    @classmethod
    def preset(cls, scale: str, **overrides: Any) -> GDConfig:
        if scale == "small":
            return cls(**overrides)
        if scale == "paper":
            paper: dict[str, Any] = {
                "image_size": 224, "grid": 32, "temporal_width": 512, "prefix_width": 2048, "layers": 12, "heads": 8,
                "encoder_channels": (128, 256, 512), "expert_width": 1024, "expert_layers": 6,
                "decoder_channels": (512, 256, 128)}
            return cls(**{**paper, **overrides})
        raise ValueError(f"unknown scale {scale!r}; valid: small, paper")
