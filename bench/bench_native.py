"""Inference latency per action chunk of the native GaussianDream, heads dropped against heads
kept, measured side by side in one run (printed, never asserted). The paper reports 531 ms per
chunk without its decoder against 569 ms with it (ratio 1.07).

- dropped: what ``gaussiandream-native`` runs: encoder, queries + TGE (Z), prefix transformer,
  Euler denoising of the chunk (the decoder is never built);
- kept: the same plus the Gaussian decoder and heads on Z and a render of the current and the
  future Gaussians (horizon 1..5), as a model that decoded at test time would;
- base: the policy without Z (the pi0.5-style row).

Usage: python bench/bench_native.py [--queries 50] [--threads 1] [--scale small]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import torch

from gdbench.geometry import intrinsics
from gdbench.models.gaussiandream.config import GDConfig
from gdbench.models.gaussiandream.data import scaled_intrinsics
from gdbench.models.gaussiandream.decoder import GaussianDecoder, unproject
from gdbench.models.gaussiandream.losses import render_maps
from gdbench.models.gaussiandream.policy import GaussianDreamPolicyNet, tokenize


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--queries", type=int, default=50)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--scale", default="small", choices=["small"])
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    cfg = GDConfig.preset(a.scale)
    torch.manual_seed(0)
    net, base = GaussianDreamPolicyNet(cfg).eval(), GaussianDreamPolicyNet(replace(cfg, use_prefix=False)).eval()
    dec = GaussianDecoder(cfg).eval()
    s, m = cfg.image_size, cfg.map_size
    K = torch.tensor(scaled_intrinsics(intrinsics(45.0, s, s), s, m), dtype=torch.float32)[None]
    Kr = torch.tensor(scaled_intrinsics(intrinsics(45.0, s, s), s, m // 2), dtype=torch.float32)[None]
    frames, wrist = torch.rand(1, cfg.frames, 3, s, s), torch.rand(1, 3, s, s)
    state, prompt = torch.randn(1, cfg.state_dim), tokenize(["pick up the milk and place it in the basket"],
                                                             cfg.prompt_tokens)

    def dropped(model: GaussianDreamPolicyNet) -> None:
        prefix, mask, _ = model.encode(frames, wrist, state, prompt)
        model.sample(prefix, mask, torch.Generator().manual_seed(0))

    def kept() -> None:
        prefix, mask, z = net.encode(frames, wrist, state, prompt)
        maps = dec(z, frames[:, -1])
        centres = unproject(maps["depth"], K, m).reshape(1, m, m, 3).permute(0, 3, 1, 2)
        for d in range(-1, cfg.horizons):
            render_maps(maps, centres if d < 0 else centres + maps["velocity"][:, d], Kr, m // 2, 2)
        net.sample(prefix, mask, torch.Generator().manual_seed(0))

    cases = {"heads dropped (gaussiandream-native)": lambda: dropped(net), "heads kept (decoder + renders)": kept,
             "base policy (no Z)": lambda: dropped(base)}
    times: dict[str, list[float]] = {k: [] for k in cases}
    with torch.no_grad():
        for fn in cases.values():
            fn()  # warm-up
        for _ in range(a.queries):  # interleaved, so drift hits every case alike
            for k, fn in cases.items():
                t = time.perf_counter()
                fn()
                times[k].append(time.perf_counter() - t)
    med = {k: sorted(v)[len(v) // 2] * 1e3 for k, v in times.items()}
    print(f"{cfg.image_size} px, grid {cfg.grid}, {cfg.denoise_steps} Euler steps, chunk {cfg.chunk}, "
          f"{a.threads} thread(s), {a.queries} queries each (median ms per chunk)")
    for k, v in med.items():
        print(f"  {k:40s} {v:8.1f} ms")
    d, kk = med["heads dropped (gaussiandream-native)"], med["heads kept (decoder + renders)"]
    print(f"  kept / dropped = {kk / d:.2f}   (paper: 569 / 531 = {569 / 531:.2f})")


if __name__ == "__main__":
    main()
