"""The native GaussianDream modules: tensor shapes at both scales (the paper's on the meta device,
no memory or compute), the base variant without Z, config checks, unprojection, and the flow-
matching action expert fitting a fixed batch."""

from __future__ import annotations

import pytest
import torch

from gdbench.models.gaussiandream.config import GDConfig
from gdbench.models.gaussiandream.decoder import GaussianDecoder, unproject
from gdbench.models.gaussiandream.policy import PAD, GaussianDreamPolicyNet, tokenize


def _inputs(cfg: GDConfig, b: int) -> tuple[torch.Tensor, ...]:
    s = cfg.image_size
    return (torch.rand(b, cfg.frames, 3, s, s), torch.rand(b, 3, s, s), torch.randn(b, cfg.state_dim),
            tokenize(["put the black bowl on the plate"] * b, cfg.prompt_tokens))


@pytest.mark.parametrize("scale", ["small", "paper"])
def test_shapes(scale: str) -> None:
    cfg = GDConfig.preset(scale)
    g2 = cfg.grid ** 2
    with torch.device("meta" if scale == "paper" else "cpu"):
        net = GaussianDreamPolicyNet(cfg)
        dec = GaussianDecoder(cfg)
        frames, wrist, state, prompt = _inputs(cfg, 2)
        prompt = prompt.to(frames.device)
        prefix, mask, z = net.encode(frames, wrist, state, prompt)
        actions = net.sample(prefix, mask)
        loss = net.action_loss(torch.zeros(2, cfg.chunk, cfg.action_dim), prefix, mask)
        maps = dec(z, frames[:, -1])
    n_tokens = 2 * g2 + cfg.prompt_tokens + 1 + g2  # image, wrist, text, state, Z
    assert prefix.shape == (2, n_tokens, cfg.prefix_width) and mask.shape == (2, n_tokens)
    assert z.shape == (2, g2, cfg.prefix_width)
    assert actions.shape == (2, cfg.chunk, cfg.action_dim) and loss.shape == ()
    s = cfg.map_size
    assert maps["quats"].shape == (2, 4, s, s) and maps["depth"].shape == (2, 1, s, s)
    assert maps["velocity"].shape == (2, cfg.horizons, 3, s, s)
    if scale == "paper":
        assert (cfg.grid, cfg.temporal_width, cfg.prefix_width, cfg.layers, cfg.heads) == (32, 512, 2048, 12, 8)
        assert s == 256 and cfg.decoder_channels == (512, 256, 128)
    else:
        assert torch.isfinite(actions).all() and torch.isfinite(loss)
        assert torch.all(maps["velocity"].abs() <= cfg.velocity_scale + 1e-6)  # tanh-bounded, horizon-scaled
        q = maps["quats"].norm(dim=1)
        torch.testing.assert_close(q, torch.ones_like(q))


def test_base_policy_has_no_prefix_z() -> None:
    cfg = GDConfig(use_prefix=False)
    net = GaussianDreamPolicyNet(cfg)
    assert net.tge is None
    prefix, _, z = net.encode(*_inputs(cfg, 1))
    assert z is None and prefix.shape[1] == 2 * cfg.grid ** 2 + cfg.prompt_tokens + 1


def test_tokenizer_and_padding_mask() -> None:
    t = tokenize(["ab", "é" * 40], 6)
    assert t[0].tolist() == [97, 98, PAD, PAD, PAD, PAD]
    assert t[1].tolist() == list("é".encode() * 3)  # UTF-8 bytes, truncated
    cfg = GDConfig()
    _, mask, _ = GaussianDreamPolicyNet(cfg).encode(*_inputs(cfg, 1))
    assert mask.sum() == cfg.prompt_tokens - len(b"put the black bowl on the plate")


def test_config_checks() -> None:
    with pytest.raises(ValueError, match="multiples of heads"):
        GDConfig(temporal_width=90, heads=4)
    with pytest.raises(ValueError, match="unknown scale 'huge'"):
        GDConfig.preset("huge")
    with pytest.raises(ValueError, match="GDConfig.grid must be a positive integer"):
        GDConfig(grid=0)
    cfg = GDConfig.preset("small", grid=4)
    assert GDConfig.from_dict(cfg.to_dict()) == cfg


def test_unproject_a_plane() -> None:
    K = torch.tensor([[[50.0, 0, 31.5], [0, 50.0, 31.5], [0, 0, 1]]])
    pts = unproject(torch.full((1, 1, 16, 16), 2.0), K, 64)
    assert pts.shape == (1, 256, 3) and torch.all(pts[..., 2] == 2.0)
    torch.testing.assert_close(pts[0, :, 0].mean(), torch.tensor(0.0), atol=1e-6, rtol=0)  # symmetric about the axis
    assert pts[0, 0, 0] < 0 and pts[0, 0, 1] < 0  # the first map pixel is top-left (x left, y up of the axis)


def test_action_expert_fits_a_fixed_batch() -> None:
    torch.manual_seed(0)
    cfg = GDConfig(grid=4, image_size=32, temporal_width=32, prefix_width=32, expert_width=64, layers=1,
                   expert_layers=1, encoder_channels=(16, 16, 32), decoder_channels=(16, 16, 16), prompt_tokens=8)
    net = GaussianDreamPolicyNet(cfg)
    inputs = _inputs(cfg, 4)
    actions = torch.rand(4, cfg.chunk, cfg.action_dim) * 2 - 1
    opt = torch.optim.AdamW(net.parameters(), lr=2e-3)
    gen = torch.Generator().manual_seed(0)
    losses = []
    for _ in range(300):
        prefix, mask, _ = net.encode(*inputs)
        loss = net.action_loss(actions, prefix, mask, gen)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert sum(losses[-20:]) / 20 < sum(losses[:20]) / 20 / 3


def test_spatial_softmax_keypoints() -> None:
    """A keypoint's position is where its logits peak (x right, y down, in [-1, 1]), its feature the
    features there; the pool gives the same G*G tokens the TGE and the prefix read."""
    from gdbench.models.gaussiandream.encoder import SpatialSoftmax

    pool = SpatialSoftmax(2, 1)
    with torch.no_grad():
        pool.logits.weight.zero_()
        pool.logits.bias.zero_()
        pool.logits.weight[0, 0] = 50.0  # keypoint 0 follows channel 0
    x = torch.zeros(1, 2, 6, 8)
    x[0, 0, 1, 6] = 1.0  # the peak: row 1 of 6, column 6 of 8
    x[0, 1, 1, 6] = 3.0
    out = pool(x)
    assert out.shape == (1, 1, 4)
    torch.testing.assert_close(out[0, 0, 2:], torch.tensor([-1 + 2 * 6 / 7, -1 + 2 * 1 / 5]), atol=1e-4, rtol=0)
    torch.testing.assert_close(out[0, 0, 1], torch.tensor(3.0), atol=1e-4, rtol=0)
    cfg = GDConfig(pool="spatial_softmax", grid=3)
    net = GaussianDreamPolicyNet(cfg)
    prefix, _, z = net.encode(*_inputs(cfg, 2))
    assert prefix.shape[1] == 3 * 9 + cfg.prompt_tokens + 1 and z is not None and z.shape == (2, 9, cfg.prefix_width)
    assert sum(p.numel() for p in net.parameters()) != sum(p.numel() for p in GaussianDreamPolicyNet(GDConfig(grid=3))
                                                          .parameters())
    with pytest.raises(ValueError, match="GDConfig.pool must be one of avg, spatial_softmax, got 'max'"):
        GDConfig(pool="max")
    with pytest.raises(ValueError, match="use_prefix needs use_images"):
        GDConfig(use_images=False)


def test_blind_policy_reads_no_frames() -> None:
    cfg = GDConfig(use_prefix=False, use_images=False)
    net = GaussianDreamPolicyNet(cfg)
    assert net.encoder is None and net.image_proj is None and net.tge is None
    frames, wrist, state, prompt = _inputs(cfg, 2)
    prefix, mask, z = net.encode(frames[:, :0], wrist[:, :0], state, prompt)
    assert z is None and prefix.shape[1] == cfg.prompt_tokens + 1 and mask.shape == prefix.shape[:2]
