"""GaussianDream in PyTorch (seed paper, section 3 and appendices B-D), at configurable scale.

- :mod:`.config`: every size as a field; ``small`` (CPU) and ``paper`` presets.
- :mod:`.encoder`: multi-scale frame features pooled to the G x G grid.
- :mod:`.temporal`: the GaussianDream queries and the Temporal Gaussian Evolution -> Z.
- :mod:`.policy`: the multimodal prefix (+ Z) and the flow-matching action expert; without Z, the
  base policy.
- :mod:`.decoder`: the training-only Gaussian decoder and heads (static, depth, appearance,
  velocity), depth unprojection.
- :mod:`.renderer`: a differentiable Gaussian renderer (RGB, depth, alpha) for the CPU.
- :mod:`.data`: training samples from demos and sidecars; :mod:`.losses`: the Gaussian objective and
  its ablation switches; :mod:`.train`: the variants, Stage I / II training with equal action
  budgets, and checkpoints (``gdbench train``); :mod:`.provenance`: what a checkpoint is and what
  trained it, readable without torch.

The inference adapter is :mod:`gdbench.policies.native` (card ``gaussiandream-native``).
"""
