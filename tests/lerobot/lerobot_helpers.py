"""Shared by the LeRobot tests: LeRobot's interpreter and randomly initialised checkpoints in it."""

from __future__ import annotations

import hashlib
import subprocess
from pathlib import Path

from gdbench.policies.lerobot import child_env, lerobot_python

HERE = Path(__file__).resolve().parent


def make_checkpoint(out: Path, layout: str = "libero", image_size: int = 0, image_keys: tuple[str, ...] = (),
                    n_action_steps: int = 10) -> Path:
    """A random ACT checkpoint folder written by LeRobot's own code (tests/lerobot/make_checkpoint.py)."""
    cmd = [str(lerobot_python()), str(HERE / "make_checkpoint.py"), str(out), "--layout", layout,
           "--n-action-steps", str(n_action_steps)]
    if image_size:
        cmd += ["--image-size", str(image_size)]
    for k in image_keys:
        cmd += ["--image-key", k]
    subprocess.run(cmd, check=True, env=child_env(), timeout=600)
    return out


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()
