"""Policies for bench/bench_throughput.py, served by `gdbench serve --policy throughput_policies:NAME`.

- ``libero``: reads both cameras at 256 px in the ``libero`` convention (what openpi-style LIBERO
  clients send), answers a seeded random chunk of 10 (5 executed);
- ``robocasa``: the same for the kitchens' ``robocasa`` convention (three cameras at 128 px, 12-D);
- ``mlp``: a small torch model (an 8-D state through four 1024-wide layers to a 10 x 7 chunk) whose
  cost per call is mostly fixed, with ``act_batch`` (for the batching server's ratio).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gdbench.policies.base import Requirements, TaskInfo


class CameraReader:
    def __init__(self, convention: str, cameras: tuple[str, ...], size: int) -> None:
        self.requirements = Requirements(cameras=cameras, image_size=size, convention=convention, replan_every=5)
        self.rng = np.random.default_rng(0)
        self.dim = 7

    def reset(self, task: TaskInfo) -> None:
        self.rng = np.random.default_rng(task.seed)
        self.dim = task.action_dim

    def act(self, obs: dict[str, Any]) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, (10, self.dim))

    def close(self) -> None:
        pass


def libero() -> CameraReader:
    return CameraReader("libero", ("agentview", "robot0_eye_in_hand"), 256)


def robocasa() -> CameraReader:
    return CameraReader("robocasa", ("robot0_agentview_left", "robot0_agentview_right", "robot0_eye_in_hand"), 128)


class MLP:
    requirements = Requirements(cameras=(), privileged=False, replan_every=5)

    def __init__(self) -> None:
        import torch

        torch.set_num_threads(1)
        torch.manual_seed(0)
        layers: list[Any] = [torch.nn.Linear(8, 1024), torch.nn.ReLU()]
        for _ in range(3):
            layers += [torch.nn.Linear(1024, 1024), torch.nn.ReLU()]
        layers.append(torch.nn.Linear(1024, 70))
        self.net = torch.nn.Sequential(*layers).eval()
        self.torch = torch

    def reset(self, task: TaskInfo) -> None:
        pass

    def batch_state(self, task: TaskInfo) -> None:
        return None

    def _forward(self, states: list[np.ndarray]) -> list[np.ndarray]:
        with self.torch.no_grad():
            x = self.torch.as_tensor(np.stack([np.asarray(s, dtype=np.float32).reshape(8) for s in states]))
            y = self.torch.tanh(self.net(x)).numpy().astype(np.float64)
        return [row.reshape(10, 7) for row in y]

    def act(self, obs: dict[str, Any]) -> np.ndarray:
        return self._forward([obs["state"]])[0]

    def act_batch(self, obs: list[dict[str, Any]], tasks: list[TaskInfo], states: list[Any]) -> list[np.ndarray]:
        return self._forward([o["state"] for o in obs])

    def close(self) -> None:
        pass


def mlp() -> MLP:
    return MLP()
