"""The gymnasium env lerobot-eval steps: one gdbench task, its episodes played by gdbench itself.

The simulation, the frozen trials, the settle steps, the step budget, success and the observation
encoding are gdbench's (``gdbench.protocol.env_server``, started with gdbench's interpreter on first
use); this env only carries actions in and observations out, in the gym layout LeRobot's
``preprocess_observation`` reads (``pixels`` and ``agent_pos``; ``info["is_success"]``,
``task_description``, ``_max_episode_steps``).

Trials: a reset that starts a rollout (``lerobot-eval``'s ``reset(options={NEW_ROLLOUT_OPTION: True})``)
plays trial ``episode_index``, then ``episode_index + stride``, ...; a reset without it once an
episode is over (gymnasium's autoreset of a finished sub-env) starts nothing and returns the
episode's last observation, so no trial is skipped or played twice. Any other reset starts the next
trial.
"""

from __future__ import annotations

import os
import subprocess
import threading
from collections import deque
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from lerobot_env_gdbench import pipe
from lerobot_env_gdbench.config import LAYOUTS

NEW_ROLLOUT = "lerobot_new_rollout"  # lerobot.envs.utils.NEW_ROLLOUT_OPTION (0.6.1)
REPO = Path(__file__).resolve().parents[3]  # an editable install from gdbench's checkout


def find_gdbench_python(given: str = "") -> Path:
    path = Path(given or os.environ.get("GDBENCH_PYTHON") or REPO / ".venv" / "bin" / "python")
    if not path.is_file():
        raise FileNotFoundError(f"gdbench's interpreter {path} does not exist: run `make setup` in gdbench's "
                                f"checkout, or set --env.gdbench_python / $GDBENCH_PYTHON to a Python with gdbench")
    return path


class GdbenchProcess:
    """gdbench's env server (``python -m gdbench.protocol.env_server``) and its pipe."""

    def __init__(self, python: Path) -> None:
        env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
        env.setdefault("MUJOCO_GL", "osmesa")
        env.setdefault("PYOPENGL_PLATFORM", "osmesa")
        self.python = python
        self.proc = subprocess.Popen([str(python), "-u", "-m", "gdbench.protocol.env_server"], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
        self.stderr: deque[str] = deque(maxlen=40)
        self._drain = threading.Thread(target=self._read, daemon=True)
        self._drain.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in iter(self.proc.stderr.readline, b""):
            self.stderr.append(line.decode(errors="replace").rstrip())

    def call(self, method: str, **kwargs: Any) -> Any:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        try:
            pipe.write_frame(self.proc.stdin, (method, kwargs))
            reply = pipe.read_frame(self.proc.stdout)
        except (EOFError, BrokenPipeError, OSError) as e:
            code = self.proc.wait(timeout=10)
            self._drain.join(timeout=2)
            tail = "\n".join(list(self.stderr)[-10:])
            raise RuntimeError(f"gdbench's env server ({self.python}) died during {method} (exit code {code}, "
                               f"{type(e).__name__}); its last output:\n{tail}") from None
        if reply[0] == "ok":
            return reply[1]
        _, kind, message, _trace = reply
        raise RuntimeError(f"gdbench: {kind} during {method}: {message}")

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self.call("close")
                self.proc.wait(timeout=20)
            except (RuntimeError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait()
        for s in (self.proc.stdin, self.proc.stdout):
            if s is not None:
                try:
                    s.close()
                except OSError:
                    pass
        self._drain.join(timeout=2)


class GdbenchEnv(gym.Env):
    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, suite: str, task: str | None, layout: str = "libero", image_size: int = 256,
                 gdbench_python: str = "", episodes_log: str = "", episode_index: int = 0, stride: int = 1,
                 render_mode: str | None = "rgb_array") -> None:
        super().__init__()
        if layout not in LAYOUTS:
            raise ValueError(f"layout {layout!r}: valid layouts are {', '.join(LAYOUTS)}")
        self.suite, self.task, self.layout = suite, str(task), layout
        self.lay = LAYOUTS[layout]
        self.image_size = int(image_size)
        self.render_mode = render_mode
        self.next_trial, self.stride = int(episode_index), int(stride)
        self.trial = -1
        self.python = find_gdbench_python(gdbench_python)
        self.episodes_log = str(Path(episodes_log).resolve()) if episodes_log else ""
        self.server: GdbenchProcess | None = None
        self.facts: dict[str, Any] = {}
        self.last: dict[str, Any] = {}
        self.done = self.success = False
        size = (self.image_size, self.image_size, 3)
        pix: spaces.Space
        if self.lay["pixels"] is None:
            pix = spaces.Box(0, 255, size, dtype=np.uint8)
        else:
            pix = spaces.Dict({n: spaces.Box(0, 255, size, dtype=np.uint8) for n in self.lay["pixels"]})
        self.observation_space = spaces.Dict(
            {"pixels": pix, "agent_pos": spaces.Box(-np.inf, np.inf, (self.lay["state_dim"],), dtype=np.float64)})
        self.action_space = spaces.Box(-1.0, 1.0, (7 if layout == "libero" else 4,), dtype=np.float32)
        self._open()  # the task's facts (instruction, budget) are read at construction, as LeRobot's envs give them

    def _open(self) -> None:
        if self.server is None:
            self.server = GdbenchProcess(self.python)
            self.facts = self.server.call("open", suite=self.suite, task=self.task,
                                          convention=f"lerobot_{self.layout}", cameras=list(self.lay["cameras"]),
                                          image_size=self.image_size, log=self.episodes_log)
            self.task_description = str(self.facts["instruction"])
            self._max_episode_steps = int(self.facts["max_steps"])

    def _gym_obs(self, obs: dict[str, Any]) -> dict[str, Any]:
        keys = self.facts["keys"]
        images = [np.asarray(obs[keys[c]], dtype=np.uint8) for c in self.lay["cameras"]]
        pixels: Any = images[0] if self.lay["pixels"] is None else dict(zip(self.lay["pixels"], images, strict=True))
        self.task_description = str(obs.get("task", self.task_description))
        return {"pixels": pixels, "agent_pos": np.asarray(obs[self.facts["state_key"]], dtype=np.float64)}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._open()
        assert self.server is not None
        if self.done and not (options or {}).get(NEW_ROLLOUT):  # gymnasium's autoreset of a finished episode
            return self._gym_obs(self.last), {"is_success": self.success, "trial": self.trial}
        self.trial, self.next_trial = self.next_trial, self.next_trial + self.stride
        self.last = self.server.call("reset", trial=self.trial)
        self.done = self.success = False
        return self._gym_obs(self.last), {"is_success": False, "trial": self.trial}

    def step(self, action: np.ndarray):
        assert self.server is not None
        a = np.asarray(action, dtype=np.float64)
        if a.ndim != 1:
            raise ValueError(f"expected a 1-D action, got shape {a.shape}")
        if self.done:  # the episode is over: its last transition again, as it ended
            return self._gym_obs(self.last), 0.0, self.success, not self.success, \
                {"is_success": self.success, "trial": self.trial}
        out = self.server.call("step", action=a)
        if out["error"]:
            raise RuntimeError(f"gdbench: {self.suite}/{self.task} trial {self.trial}: {out['error']}")
        self.last = out["obs"]
        self.done, self.success = bool(out["done"]), bool(out["success"])
        info = {"is_success": self.success, "trial": self.trial, "steps": int(out["steps"])}
        return self._gym_obs(self.last), float(self.success), self.done and self.success, \
            self.done and not self.success, info

    def render(self) -> np.ndarray | None:
        if not self.last:
            return None
        return np.asarray(self.last[self.facts["keys"][self.lay["cameras"][0]]], dtype=np.uint8)

    def close(self) -> None:
        if self.server is not None:
            self.server.close()
            self.server = None
