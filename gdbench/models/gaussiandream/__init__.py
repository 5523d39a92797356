"""GaussianDream in PyTorch (seed paper, section 3 and appendices B-D), at configurable scale.

Modules: :mod:`.renderer` (a differentiable 3D Gaussian renderer that runs on the CPU).
"""
