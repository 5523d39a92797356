"""Seeds derived from names, never from global RNG state or process order (no imports: usable by every layer)."""

from __future__ import annotations

import hashlib


def derive_seed(*parts: object) -> int:
    """A 63-bit seed from the parts' text (stable across processes, machines and Python versions)."""
    text = "/".join(str(p) for p in parts)
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "little") >> 1


def trial_seed(suite: str, task: str, trial: int) -> int:
    """Seed of the scene of trial ``trial`` of ``suite/task`` (the frozen init states are drawn from it)."""
    return derive_seed("scene", suite, task, trial)


def policy_episode_seed(policy_seed: int, suite: str, task: str, trial: int) -> int:
    """Seed handed to the policy for one episode."""
    return derive_seed("policy", policy_seed, suite, task, trial)
