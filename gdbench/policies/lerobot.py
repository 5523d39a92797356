"""LeRobot checkpoints through the common adapter (adapter ``lerobot``, card ``policies/lerobot.toml``).

LeRobot 0.6 needs Python >= 3.12 and numpy 2, gdbench Python 3.11 and numpy 1 (robosuite 1.5's mink),
so the checkpoint runs in LeRobot's own interpreter (``.venv-lerobot``, made by ``make setup``, or
``$GDBENCH_LEROBOT_PYTHON``): this adapter starts ``lerobot_env_gdbench.policy_worker`` there
(``integrations/lerobot_env_gdbench``) and talks to it over a pipe (:mod:`gdbench.policies.pipe`).
The worker loads the folder with LeRobot's own factory (``get_policy_class(config.type)``,
``from_pretrained``, the saved processors of ``make_pre_post_processors``), resets the policy at
every episode and answers with ``select_action``, as ``lerobot-eval`` does.

What the policy sees is what LeRobot's own env for that benchmark gives it, named by a *layout*:

- ``libero`` (convention ``lerobot_libero``; gdbench's LIBERO-style and official suites): the agent view
  as ``observation.images.image`` and the wrist view as ``observation.images.image2``, rotated 180
  degrees as LeRobot's ``LiberoProcessorStep`` turns them, at the render size; ``observation.state``
  the 8-D eef position, axis-angle and gripper qpos; ``task`` the instruction.
- ``metaworld`` (convention ``lerobot_metaworld``): ``observation.image`` from corner2 at the position
  LeRobot's env moves it to, mirrored as that env returns it; ``observation.state`` the first 4 values
  of the 39-D state (hand xyz, gripper), as its ``agent_pos``.

``layout = "auto"`` picks the one layout whose keys give every input feature the checkpoint declares
(``config.json``'s ``input_features``). ``features = {camera = "key", state = "key"}`` renames a
layout's keys for a checkpoint trained on other names (``{agentview = "observation.images.front"}``).
Only the cameras whose keys the policy reads are rendered, at the size its features declare. A
feature the suite cannot give is a :class:`PolicySetupError` naming what the policy wants and what
the layout offers.

The policy decides how many actions one observation fixes: for a queue policy (ACT without temporal
ensembling, SmolVLA, pi0, Diffusion with one observation step) one query returns ``n_action_steps``
actions (``select_action`` called that often on one observation: the same actions it would give on
fresh ones, since it reads the batch only when its queue is empty); otherwise gdbench queries every
step. The run records the checkpoint (its type, the sha256 of its weights, its folder, LeRobot's
versions) in ``run.json`` (``config.policy_checkpoint``); the row label shows type and hash.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from gdbench.childproc import ChildProcess
from gdbench.errors import PolicyError, PolicySetupError
from gdbench.paths import REPO_DIR
from gdbench.policies import pipe
from gdbench.policies.base import Requirements, TaskInfo
from gdbench.policies.conventions import get_convention

SETUP_HINT = "run `make setup` (it creates .venv-lerobot with lerobot 0.6.1 and gdbench's plugin)"
LAYOUTS = {"libero": "lerobot_libero", "metaworld": "lerobot_metaworld"}
STATE = "state"  # the name `features` gives the state in a rename


# a training made by gdbench ablate --train (gdbench.policies.lerobot_train): its record beside lerobot-train's
# output, whose last checkpoint is the folder the card loads
TRAINING_RECORD = "gdbench_training.json"
LAST_CHECKPOINT = ("lerobot", "checkpoints", "last", "pretrained_model")


def training_of(folder: Path) -> Path | None:
    """The training folder whose last checkpoint ``folder`` is, None when ``folder`` is not the checkpoint
    of a training made here (a LeRobot checkpoint from elsewhere)."""
    folder = Path(folder)
    if folder.name != LAST_CHECKPOINT[-1] or len(folder.parents) < len(LAST_CHECKPOINT):
        return None
    root = folder.parents[len(LAST_CHECKPOINT) - 1]
    return root if (root / TRAINING_RECORD).is_file() and root.joinpath(*LAST_CHECKPOINT) == folder else None


def recorded_input_size(folder: Path) -> int | None:
    """The frame size a checkpoint trained here was trained from when its dataset was resized down
    (``export_lerobot(image_size=)``): the suite renders that size and the card resizes alike."""
    root = training_of(folder)
    if root is None:
        return None
    size = json.loads((root / TRAINING_RECORD).read_text()).get("input_size")
    return int(size) if size else None


def lerobot_python() -> Path:
    """LeRobot's interpreter: ``$GDBENCH_LEROBOT_PYTHON``, else the checkout's ``.venv-lerobot``."""
    env = os.environ.get("GDBENCH_LEROBOT_PYTHON")
    path = Path(env) if env else REPO_DIR / ".venv-lerobot" / "bin" / "python"
    if not path.is_file():
        where = f"$GDBENCH_LEROBOT_PYTHON={env}" if env else str(path)
        raise PolicySetupError(f"LeRobot policies run in LeRobot's own interpreter, and there is none at {where}; "
                               f"{SETUP_HINT}, or point $GDBENCH_LEROBOT_PYTHON at a Python with lerobot and "
                               f"integrations/lerobot_env_gdbench installed")
    return path


def child_env() -> dict[str, str]:
    """The environment of a child in another interpreter: none of this venv's Python variables, no hub."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
    env.update(PYTHONNOUSERSITE="1", PYTHONDONTWRITEBYTECODE="1", HF_HUB_OFFLINE="1", TRANSFORMERS_OFFLINE="1",
               HF_DATASETS_OFFLINE="1", TOKENIZERS_PARALLELISM="false")
    return env


class LeRobotWorker(ChildProcess):
    """The checkpoint's process in LeRobot's interpreter and its request/reply pipe."""

    def __init__(self, checkpoint: Path, device: str, threads: int) -> None:
        python = lerobot_python()
        cmd = [str(python), "-u", "-m", "lerobot_env_gdbench.policy_worker", str(checkpoint),
               "--device", device, "--threads", str(threads)]
        super().__init__(cmd, child_env(), name="the LeRobot worker", read_frame=pipe.read_frame,
                         write_frame=pipe.write_frame, error=PolicyError, hint=_setup_hint)


def _setup_hint(output: str) -> str:
    missing = "No module named 'lerobot_env_gdbench'" in output or "No module named 'lerobot'" in output
    return SETUP_HINT if missing else ""


def layout_keys(layout: str, features: dict[str, str]) -> dict[str, str]:
    """A layout's keys after the card's renames: {gdbench camera or "state": policy feature key}."""
    conv = get_convention(LAYOUTS[layout])
    keys = {**dict(conv.camera_keys), STATE: conv.state_key}
    unknown = [k for k in features if k not in keys]
    if unknown:
        raise PolicySetupError(f"features: the {layout} layout has no {unknown}; it maps "
                               f"{', '.join(f'{k} -> {v}' for k, v in keys.items())} (rename those)")
    return {**keys, **features}


def choose_layout(layout: str, wanted: dict[str, dict[str, Any]], features: dict[str, str]) -> str:
    """The layout to serve (``auto``: the one whose keys give every feature the policy reads)."""
    if layout != "auto":
        if layout not in LAYOUTS:
            raise PolicySetupError(f"layout {layout!r} is not one of auto, {', '.join(LAYOUTS)}")
        return layout
    def offers(name: str) -> set[str]:
        conv = get_convention(LAYOUTS[name])
        if any(k not in conv.camera_keys and k != STATE for k in features):
            return set()  # the renames name cameras of another layout
        return set(layout_keys(name, features).values())

    fits = [name for name in LAYOUTS if offers(name) and set(wanted) <= offers(name)]
    if len(fits) == 1:
        return fits[0]
    offered = {name: sorted(offers(name)) for name in LAYOUTS}
    raise PolicySetupError(f"layout auto: the policy reads {sorted(wanted)}, which "
                           f"{'no' if not fits else 'more than one'} layout gives ({offered}); set layout= "
                           f"({', '.join(LAYOUTS)}) and rename keys with features={{camera = \"key\"}}")


class LeRobotPolicy:
    """A LeRobot checkpoint folder behind the :class:`Policy` protocol (see the module docstring)."""

    def __init__(self, path: str = "", layout: str = "auto", features: dict[str, str] | None = None,
                 device: str = "cpu", threads: int = 1, seed: int = 0) -> None:
        if not path:
            raise ValueError("the lerobot policy needs path=: a LeRobot checkpoint folder (config.json, "
                             "model.safetensors and its processors, as lerobot-train's pretrained_model)")
        folder = Path(path).expanduser()
        if not folder.is_dir():
            raise PolicySetupError(f"path {path!r} is not a folder; give a LeRobot checkpoint folder (for "
                                   f"lerobot-train's output: outputs/train/RUN/checkpoints/last/pretrained_model)")
        if features is not None and not (isinstance(features, dict)
                                         and all(isinstance(v, str) for v in features.values())):
            raise ValueError(f"features must map cameras (or 'state') to the checkpoint's feature names, e.g. "
                             f"{{agentview = \"observation.images.front\"}}; got {features!r}")
        renames = {str(k): str(v) for k, v in (features or {}).items()}
        self.worker = LeRobotWorker(folder.resolve(), device, int(threads))
        try:
            self.meta = self.worker.call("describe", PolicySetupError)
            wanted = {k: f for k, f in self.meta["input_features"].items()}
            self.layout = choose_layout(layout, wanted, renames)
            keys = layout_keys(self.layout, renames)
            given = set(keys.values())
            missing = sorted(k for k in wanted if k not in given)
            if missing:
                raise PolicySetupError(
                    f"the LeRobot policy at {folder} reads {missing}, which the {self.layout} layout does not "
                    f"give: it wants {sorted(wanted)}; the suite offers {sorted(given)} "
                    f"({', '.join(f'{k} -> {v}' for k, v in keys.items())}); rename with "
                    f"features={{camera = \"key\"}} or choose layout= ({', '.join(LAYOUTS)})")
            self.keys = {k: v for k, v in keys.items() if v in wanted}  # what is sent
            cameras = tuple(k for k in self.keys if k != STATE)
            sizes = {tuple(wanted[self.keys[c]]["shape"][-2:]) for c in cameras}
            if len(sizes) > 1 or any(h != w for h, w in sizes):
                raise PolicySetupError(f"the policy's images have sizes {sorted(sizes)}; gdbench renders every "
                                       f"camera of a policy square at one size")
            size = int(next(iter(sizes))[0]) if sizes else 256
            # trained here on frames resized down: render what the demos held, resize as the export did
            source = recorded_input_size(folder.absolute()) if sizes else None  # (checkpoints/last: a link)
            self.resize_to = size if source and source != size else None
            size = source or size
            state = wanted.get(self.keys.get(STATE, ""), None)
            conv = get_convention(LAYOUTS[self.layout])
            if state is not None and conv.state_dim is not None and list(state["shape"]) != [conv.state_dim]:
                raise PolicySetupError(f"the policy reads a {state['shape']} state as {self.keys[STATE]}; the "
                                       f"{self.layout} layout gives {conv.state_dim} values")
            self.steps = int(self.meta["steps_per_query"])
            self.requirements = Requirements(cameras=cameras, image_size=size, convention=conv.name,
                                             replan_every=self.steps)
        except BaseException:
            self.worker.close()
            raise
        self.identity = f"{self.meta['type']}-{self.meta['weights_sha256'][:12]}"
        # what run.json records of the weights (gdbench.protocol.labels.checkpoint_record)
        self.checkpoint = {"kind": "lerobot", "type": self.meta["type"], "weights_sha256": self.meta["weights_sha256"],
                           "folder": self.meta["folder"], "layout": self.layout, "keys": dict(self.keys),
                           "steps_per_query": self.steps, "versions": self.meta["versions"]}
        # the convention's key of each feature sent -> the checkpoint's name for it
        self._renamed = {conv.camera_keys.get(k, conv.state_key): v for k, v in self.keys.items()}
        self._images = [self.keys[c] for c in cameras]  # the checkpoint's names of the frames sent

    def reset(self, task: TaskInfo) -> None:
        self.worker.call("reset", seed=int(task.seed))

    def act(self, obs: dict[str, Any]) -> np.ndarray:
        sent = {self._renamed[k]: v for k, v in obs.items() if k in self._renamed}
        if self.resize_to is not None:
            from gdbench.models.gaussiandream.data import resize_frames

            for k in self._images:
                sent[k] = resize_frames(sent[k], self.resize_to)
        sent["task"] = obs["task"]
        return np.asarray(self.worker.call("act", obs=sent, steps=self.steps), dtype=np.float64)

    def close(self) -> None:
        self.worker.close()
