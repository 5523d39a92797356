"""Write a randomly initialised LeRobot ACT checkpoint folder, as lerobot-train saves one (run with
LeRobot's interpreter: ``.venv-lerobot/bin/python tests/lerobot/make_checkpoint.py OUT --layout libero``).

The folder holds config.json, model.safetensors and the saved pre- and post-processors (normalisation
with the statistics given here), so gdbench's ``lerobot`` card and ``lerobot-eval`` load it the way they
load a trained one. No backbone weights are downloaded (``pretrained_backbone_weights=None``).
"""

from __future__ import annotations

import argparse

import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.act.modeling_act import ACTPolicy
from lerobot.policies.factory import make_pre_post_processors

LAYOUTS = {
    "libero": ({"observation.images.image": 3, "observation.images.image2": 3}, 8, 7),
    "metaworld": ({"observation.image": 3}, 4, 4),
}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--layout", default="libero", choices=list(LAYOUTS))
    ap.add_argument("--image-size", type=int, default=0)
    ap.add_argument("--image-key", action="append", default=[], help="replace the layout's image keys")
    ap.add_argument("--n-action-steps", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.manual_seed(args.seed)
    images, state_dim, action_dim = LAYOUTS[args.layout]
    if args.image_key:
        images = {k: 3 for k in args.image_key}
    size = args.image_size or (256 if args.layout == "libero" else 480)
    inputs = {k: PolicyFeature(type=FeatureType.VISUAL, shape=(c, size, size)) for k, c in images.items()}
    inputs["observation.state"] = PolicyFeature(type=FeatureType.STATE, shape=(state_dim,))
    outputs = {"action": PolicyFeature(type=FeatureType.ACTION, shape=(action_dim,))}
    cfg = ACTConfig(input_features=inputs, output_features=outputs, pretrained_backbone_weights=None,
                    chunk_size=args.n_action_steps, n_action_steps=args.n_action_steps, dim_model=64,
                    n_heads=2, dim_feedforward=128, n_encoder_layers=1, n_decoder_layers=1, use_vae=False,
                    device="cpu")
    policy = ACTPolicy(cfg)
    stats = {k: {"mean": torch.full((c, 1, 1), 0.5), "std": torch.full((c, 1, 1), 0.25)} for k, c in images.items()}
    stats["observation.state"] = {"mean": torch.zeros(state_dim), "std": torch.ones(state_dim)}
    stats["action"] = {"mean": torch.zeros(action_dim), "std": torch.full((action_dim,), 0.3)}
    pre, post = make_pre_post_processors(cfg, dataset_stats=stats)
    policy.save_pretrained(args.out)
    pre.save_pretrained(args.out)
    post.save_pretrained(args.out)


if __name__ == "__main__":
    main()
