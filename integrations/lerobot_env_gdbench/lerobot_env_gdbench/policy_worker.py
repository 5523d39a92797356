"""A LeRobot checkpoint answering gdbench's queries over a pipe (the ``lerobot`` policy card).

gdbench (Python 3.11, numpy 1) cannot import LeRobot (Python >= 3.12, numpy 2), so its ``lerobot``
adapter (``gdbench/policies/lerobot.py``) starts this program with the LeRobot interpreter
(``.venv-lerobot``) and sends it observations already in the layout LeRobot's own env for that
benchmark gives (keys, image orientation, state). Everything here is LeRobot's own code: the policy
class from ``get_policy_class(config.type)``, ``from_pretrained`` on the checkpoint folder, its saved
pre- and post-processors from ``make_pre_post_processors``, ``reset()`` at each episode and
``select_action`` for every action, as ``lerobot-eval``'s rollout calls them.

A query asks for ``steps`` actions from one observation. That is exact only for policies whose
``select_action`` reads the observation solely when its action queue is empty (ACT without temporal
ensembling, SmolVLA, pi0, pi0.5, Diffusion with one observation step): :func:`steps_per_query` says
how many actions one observation decides (``n_action_steps``), else 1 (Diffusion's observation
history, ACT's temporal ensembling read every step's observation), and gdbench then queries every step.

Protocol: requests ``(method, kwargs)`` on stdin, replies ``("ok", value)`` or ``("error", type,
message, traceback)`` on the process's original stdout (whatever LeRobot prints goes to stderr), in
the frames of :mod:`lerobot_env_gdbench.pipe`.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import sys
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from lerobot_env_gdbench import pipe

# select_action reads the batch only when the action queue is empty (checked in LeRobot 0.6.1's source)
QUEUE_POLICIES = ("act", "smolvla", "pi0", "pi05", "pi0_fast", "diffusion", "vqbet")


def weights_digest(folder: Path) -> str:
    """sha256 of the checkpoint's weights (model.safetensors), the identity run.json records."""
    h = hashlib.sha256()
    with open(folder / "model.safetensors", "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def steps_per_query(config: Any) -> int:
    """How many actions one observation decides for this policy (see the module docstring)."""
    kind = str(config.type)
    n_action = int(getattr(config, "n_action_steps", 1) or 1)
    if kind not in QUEUE_POLICIES or int(getattr(config, "n_obs_steps", 1) or 1) != 1:
        return 1
    if getattr(config, "temporal_ensemble_coeff", None) is not None:
        return 1
    return max(1, n_action)


class Worker:
    def __init__(self, folder: Path, device: str, threads: int) -> None:
        import torch
        from lerobot.configs.policies import PreTrainedConfig
        from lerobot.policies.factory import get_policy_class, make_pre_post_processors

        torch.set_num_threads(threads)
        self.torch = torch
        self.folder = folder
        if not (folder / "config.json").is_file() or not (folder / "model.safetensors").is_file():
            raise FileNotFoundError(f"{folder} is not a LeRobot checkpoint folder (it needs config.json and "
                                    f"model.safetensors, as lerobot-train's checkpoints/*/pretrained_model has)")
        config = PreTrainedConfig.from_pretrained(str(folder))
        config.device = device
        if hasattr(config, "pretrained_backbone_weights"):
            config.pretrained_backbone_weights = None  # the weights come from the checkpoint; no hub download
        self.config = config
        self.policy = get_policy_class(config.type).from_pretrained(str(folder), config=config)
        self.policy.eval()
        self.pre, self.post = make_pre_post_processors(
            config, pretrained_path=str(folder),
            preprocessor_overrides={"device_processor": {"device": device}})
        self.steps = steps_per_query(config)

    def describe(self) -> dict[str, Any]:
        import lerobot
        import torch

        def features(fs: dict[str, Any]) -> dict[str, Any]:
            return {k: {"type": str(getattr(f.type, "name", f.type)), "shape": list(f.shape)} for k, f in fs.items()}

        return {"type": str(self.config.type), "input_features": features(self.config.input_features),
                "output_features": features(self.config.output_features), "steps_per_query": self.steps,
                "n_action_steps": int(getattr(self.config, "n_action_steps", 1) or 1),
                "weights_sha256": weights_digest(self.folder), "folder": str(self.folder.resolve()),
                "versions": {"lerobot": getattr(lerobot, "__version__", "?"), "torch": torch.__version__,
                             "numpy": np.__version__, "python": sys.version.split()[0]}}

    def reset(self, seed: int) -> None:
        self.policy.reset()
        self.torch.manual_seed(int(seed) % (2**63))  # a sampling policy's noise, per episode

    def batch(self, obs: dict[str, Any]) -> dict[str, Any]:
        """LeRobot's batch of one observation, as its ``preprocess_observation`` builds it: images float32
        (1, C, H, W) in [0, 1], the state float32 (1, D), the task text as a one-element list."""
        torch = self.torch
        out: dict[str, Any] = {}
        for key, value in obs.items():
            if key == "task":
                out["task"] = [str(value)]
                continue
            a = np.asarray(value)
            if a.dtype == np.uint8 and a.ndim == 3:
                out[key] = torch.from_numpy(np.ascontiguousarray(a)).permute(2, 0, 1)[None].float() / 255
            else:
                out[key] = torch.from_numpy(np.asarray(a, dtype=np.float32))[None]
        return out

    def act(self, obs: dict[str, Any], steps: int) -> np.ndarray:
        batch = self.pre(self.batch(obs))
        actions = []
        with self.torch.inference_mode():
            for _ in range(int(steps)):
                a = self.post(self.policy.select_action(batch))
                actions.append(a.to("cpu").float().numpy().reshape(-1))
        return np.stack(actions).astype(np.float64)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # LeRobot's prints go to stderr; frames to the original stdout
    sys.stdout = sys.stderr
    stdin = sys.stdin.buffer
    worker: Worker | None = None
    startup: BaseException | None = None
    try:
        worker = Worker(Path(args.checkpoint).expanduser(), args.device, args.threads)
    except Exception as e:  # noqa: BLE001 - told to gdbench at the first request
        startup = e
        startup_trace = traceback.format_exc()
    while True:
        try:
            method, kwargs = pipe.read_frame(stdin)
        except EOFError:
            return
        try:
            if method == "close":
                pipe.write_frame(out, ("ok", None))
                return
            if worker is None:
                assert startup is not None
                pipe.write_frame(out, ("error", type(startup).__name__, str(startup), startup_trace))
                continue
            if method == "describe":
                value: Any = worker.describe()
            elif method == "reset":
                value = worker.reset(**kwargs)
            elif method == "act":
                value = worker.act(**kwargs)
            else:
                raise ValueError(f"unknown method {method!r}")
            pipe.write_frame(out, ("ok", value))
        except Exception as e:  # noqa: BLE001 - every error goes back to gdbench
            pipe.write_frame(out, ("error", type(e).__name__, str(e), traceback.format_exc()))


if __name__ == "__main__":
    main()
