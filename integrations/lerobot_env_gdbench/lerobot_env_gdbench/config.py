"""``--env.type=gdbench``: LeRobot's env config for gdbench's suites.

``lerobot-eval --env.type=gdbench --env.suite=libero_object --env.task=TASK --policy.path=CKPT
--eval.n_episodes=N`` runs gdbench's frozen trials of one task: sub-env ``k`` of ``--eval.batch_size B``
plays trials ``k, k + B, k + 2B, ...`` (episode ``i`` is trial ``i`` for ``B = 1``), and the success
LeRobot reports is gdbench's. ``layout`` says which LeRobot env the policy was trained for, so its
observations have that env's keys, orientation and state (``libero``: ``observation.images.image`` and
``image2``, 8-D state; ``metaworld``: ``observation.image`` from corner2, 4-D state); gdbench encodes them
with its ``lerobot_<layout>`` convention.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig

# per layout: the gdbench cameras rendered, the gym observation's pixel keys, the state size
LAYOUTS: dict[str, dict[str, Any]] = {
    "libero": {"cameras": ("agentview", "robot0_eye_in_hand"), "pixels": ("image", "image2"), "state_dim": 8,
               "image_size": 256, "fps": 20},
    "metaworld": {"cameras": ("corner2_lerobot",), "pixels": None, "state_dim": 4, "image_size": 480, "fps": 80},
}


@EnvConfig.register_subclass("gdbench")
@dataclass
class GdbenchEnvConfig(EnvConfig):
    suite: str = "libero_object"  # a gdbench suite (gdbench list suites), official_* included
    task: str | None = None  # one of its tasks (gdbench list tasks --suite SUITE)
    layout: str = "libero"  # the LeRobot env the policy expects: libero or metaworld
    image_size: int = 0  # render size (0: the layout's, 256 for libero, 480 for metaworld)
    gdbench_python: str = ""  # gdbench's interpreter (default: $GDBENCH_PYTHON, else the checkout's .venv)
    episodes_log: str = ""  # a JSONL file: one line per finished episode (trial, success, state hashes)
    fps: int = 20
    episode_length: int | None = None  # gdbench's step budget decides; shown here for LeRobot's logs
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.layout not in LAYOUTS:
            raise ValueError(f"--env.layout={self.layout!r}: valid layouts are {', '.join(LAYOUTS)}")
        lay = LAYOUTS[self.layout]
        if self.image_size <= 0:
            self.image_size = int(lay["image_size"])
        self.fps = int(lay["fps"])
        size = (self.image_size, self.image_size, 3)
        self.features = {"action": PolicyFeature(type=FeatureType.ACTION, shape=(7 if self.layout == "libero" else 4,)),
                         "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(lay["state_dim"],))}
        self.features_map = {"action": "action", "agent_pos": "observation.state"}
        if lay["pixels"] is None:
            self.features["pixels"] = PolicyFeature(type=FeatureType.VISUAL, shape=size)
            self.features_map["pixels"] = "observation.image"
        else:
            for name in lay["pixels"]:
                self.features[f"pixels/{name}"] = PolicyFeature(type=FeatureType.VISUAL, shape=size)
                self.features_map[f"pixels/{name}"] = f"observation.images.{name}"

    @property
    def gym_kwargs(self) -> dict[str, Any]:
        return {"suite": self.suite, "task": self.task, "layout": self.layout, "image_size": self.image_size,
                "gdbench_python": self.gdbench_python, "episodes_log": self.episodes_log}

    def create_envs(self, n_envs: int, use_async_envs: bool = False) -> dict[str, dict[int, Any]]:
        import gymnasium as gym

        from lerobot_env_gdbench.env import GdbenchEnv

        if not self.task:
            raise ValueError(f"--env.task is required: a task of gdbench's suite {self.suite!r} "
                             f"(`gdbench list tasks --suite {self.suite}`)")
        kwargs = self.gym_kwargs

        def one(k: int) -> Any:
            return lambda: GdbenchEnv(**kwargs, episode_index=k, stride=n_envs)

        fns = [one(k) for k in range(n_envs)]
        if use_async_envs and n_envs > 1:
            vec = gym.vector.AsyncVectorEnv(fns, context="forkserver",
                                            autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
        else:
            vec = gym.vector.SyncVectorEnv(fns, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
        return {self.suite: {0: vec}}
