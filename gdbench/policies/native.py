"""The native GaussianDream policy (adapter ``gaussiandream_native``): a ``gdbench train``
checkpoint run in-process.

Only the inference path is built: the frame encoder, the queries and TGE producing Z (absent for
the base variant; the blind variant has no encoder and asks for no camera), the prefix
transformer and the flow-matching action expert. The Gaussian
decoder, its heads and the renderer are training-only and are never constructed here (their
weights in the checkpoint are not even read). The policy reads what the model was trained on,
through the ``gdbench`` convention: the agent view at the model's history offsets and the wrist
view in robosuite's raw orientation at the model's image size (the demos' size), the 8-D state
and the instruction; it answers a chunk of actions, de-normalised with the training statistics.
Each episode's flow-matching noise comes from its own generator seeded by the episode seed, so a
run's numbers do not depend on the worker count. With ``gdbench run --batch K`` the K episodes of
a block share one forward pass, whose floating-point rounding can differ from one episode at a
time by about 1e-6; the blocks are fixed by the plan, so a run is reproduced by the same
``--batch`` (``run.json`` records it), and runs to be compared trial by trial should share it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from gdbench.models.gaussiandream.config import GDConfig
from gdbench.models.gaussiandream.data import resize_frames
from gdbench.models.gaussiandream.policy import GaussianDreamPolicyNet, tokenize
from gdbench.models.gaussiandream.provenance import read_meta
from gdbench.policies.base import Requirements, TaskInfo

CAMERAS = ("agentview", "robot0_eye_in_hand")


def load_policy_net(checkpoint: Path, weights: str = "ema") -> tuple[GaussianDreamPolicyNet, dict[str, Any]]:
    """The inference network of a checkpoint (``weights``: ``ema`` or ``online``) and its metadata."""
    from safetensors import safe_open

    meta = read_meta(checkpoint)
    cfg = GDConfig.from_dict(meta["model"])
    net = GaussianDreamPolicyNet(cfg)
    if weights == "ema":
        f, prefix = checkpoint / "ema.safetensors", ""
    elif weights == "online":
        f, prefix = checkpoint / "model.safetensors", "policy."
    else:
        raise ValueError(f"weights must be 'ema' or 'online', got {weights!r}")
    with safe_open(str(f), framework="pt") as sf:
        state = {k[len(prefix):]: sf.get_tensor(k) for k in sf.keys() if k.startswith(prefix)}  # noqa: SIM118
    net.load_state_dict(state)  # strict: the decoder's tensors were filtered out above
    net.eval()
    return net, meta


class NativeGaussianDream:
    """A trained native GaussianDream (or base) checkpoint behind the :class:`Policy` protocol."""

    def __init__(self, checkpoint: str, weights: str = "ema", replan_every: int = 5, threads: int = 1,
                 seed: int = 0) -> None:
        path = Path(checkpoint).expanduser()
        if not path.is_dir():
            raise ValueError(f"checkpoint {checkpoint!r} is not a folder; train one with "
                             f"`gdbench train --data DIR --out CKPT`")
        torch.set_num_threads(int(threads))
        self.net, meta = load_policy_net(path, weights)
        self.cfg: GDConfig = self.net.cfg
        self.variant = str(meta["train"]["variant"])
        self.step = int(meta["step"])
        # what it runs, as run labels show it (gdbench.protocol.labels): "full-2500", "A-3000-online", by its
        # action-loss steps (the budget every variant shares; Stage I comes on top of it)
        actions = int(meta.get("action_steps", self.step))
        self.identity = f"{self.variant}-{actions}" + ("" if weights == "ema" else f"-{weights}")
        norm = meta["norm"]
        self.a_mean, self.a_std = np.asarray(norm["action_mean"]), np.asarray(norm["action_std"])
        self.s_mean = torch.tensor(norm["state_mean"], dtype=torch.float32)
        self.s_std = torch.tensor(norm["state_std"], dtype=torch.float32)
        if not 1 <= replan_every <= self.cfg.chunk:
            raise ValueError(f"replan_every must be in 1..{self.cfg.chunk} (the chunk), got {replan_every}")
        # frames as the demos held them (a suite's own size, e.g. the official 256), resized to the model's
        # image_size by the loader's own resize (gdbench.models.gaussiandream.data.resize_frames)
        self.input_size = int(meta.get("input_size") or self.cfg.image_size)
        blind = not self.cfg.use_images  # the blind floor asks for no camera (nothing is rendered for it)
        self.requirements = Requirements(cameras=() if blind else CAMERAS, image_size=self.input_size,
                                         history=(0,) if blind else self.cfg.history, convention="gdbench",
                                         replan_every=int(replan_every))
        self.generator = torch.Generator().manual_seed(seed)
        self.prompt = ""

    def reset(self, task: TaskInfo) -> None:
        self.generator = self.batch_state(task)
        self.prompt = task.instruction

    def batch_state(self, task: TaskInfo) -> torch.Generator:
        return torch.Generator().manual_seed(int(task.seed) % (2**63))

    def _inputs(self, obs: list[dict[str, Any]]) -> tuple[torch.Tensor, ...]:
        t = self.cfg.frames

        def img(a: Any) -> torch.Tensor:
            return torch.from_numpy(np.ascontiguousarray(a)).movedim(-1, -3).float() / 255.0

        state = torch.stack([torch.as_tensor(np.asarray(o["state"], dtype=np.float32)) for o in obs])
        prompt = tokenize([str(o.get("instruction", self.prompt)) for o in obs], self.cfg.prompt_tokens)
        state = (state - self.s_mean) / self.s_std
        if not self.cfg.use_images:
            none = torch.zeros((len(obs), 0))
            return none, none, state, prompt
        frames, wrist = [], []
        for o in obs:
            agent, hand = np.asarray(o["agentview_image"]), np.asarray(o["robot0_eye_in_hand_image"])
            if agent.ndim == 3:
                agent = agent[None]
            if agent.shape[0] != t or agent.shape[1] != self.input_size:
                raise ValueError(f"expected the agent view as {t} frames of {self.input_size} px, got {agent.shape}")
            frames.append(img(resize_frames(agent, self.cfg.image_size)))
            wrist.append(img(resize_frames(hand[-1] if hand.ndim == 4 else hand, self.cfg.image_size)))
        return torch.stack(frames), torch.stack(wrist), state, prompt

    @torch.no_grad()
    def _act(self, obs: list[dict[str, Any]], generators: list[torch.Generator]) -> list[np.ndarray]:
        prefix, mask, _ = self.net.encode(*self._inputs(obs))
        shape = (self.cfg.chunk, self.cfg.action_dim)
        noise = torch.stack([torch.randn(shape, generator=g) for g in generators])  # each episode's own
        a = self.net.sample(prefix, mask, noise=noise).double().numpy()
        return [np.clip(x * self.a_std + self.a_mean, -1.0, 1.0) for x in a]

    def act(self, obs: dict[str, Any]) -> np.ndarray:
        return self._act([obs], [self.generator])[0]

    def act_batch(self, obs: list[dict[str, Any]], tasks: list[TaskInfo], states: list[Any]) -> list[np.ndarray]:
        return self._act(obs, list(states))

    def close(self) -> None:
        pass
