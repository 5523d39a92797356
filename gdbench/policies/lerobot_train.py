"""LeRobot baselines trained by LeRobot's own ``lerobot-train``, for gdbench's grids.

``gdbench ablate --train`` trains a variant whose ``train`` is ``lerobot:<recipe>`` (``act``,
``diffusion``) with :func:`train_lerobot`: ``lerobot-train`` in LeRobot's interpreter
(``.venv-lerobot``, offline: ``--dataset.root``, no hub, no pretrained backbone), on the LeRobot export
of the same demos the native variants train on, for the same number of optimiser steps at the same
batch (the same samples seen). The variant then runs the checkpoint through the ``lerobot`` card.

One training's folder::

    <ckpt>/lerobot/                 lerobot-train's --output_dir (checkpoints/<step>/, checkpoints/last)
    <ckpt>/train.log                lerobot-train's output, every segment appended
    <ckpt>/gdbench_training.json    what gdbench asked for and what it cost (see :func:`provenance`)

A training stopped part-way resumes from its last checkpoint (``lerobot-train --resume``; checkpoints
every :func:`save_every` steps); one trained with another recipe, batch, seed or dataset is refused
rather than resumed or reused. Older numbered checkpoints are removed once a newer one is saved.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
import shutil
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from gdbench.errors import GdbenchError, PolicySetupError
from gdbench.models.gaussiandream.provenance import sha256_files
from gdbench.policies.lerobot import LAST_CHECKPOINT, SETUP_HINT, TRAINING_RECORD, child_env, lerobot_python

FORMAT = "gdbench-lerobot-training/1"
RECORD = TRAINING_RECORD
# lerobot-train's policy options of each recipe, for a CPU budget (the field's defaults need a GPU):
# ACT at LeRobot's defaults took 20 s a batch-8 step here (a 512-wide transformer over two ResNet-18
# maps of 256 px views); this one is 256 wide with a 20-step chunk, on frames exported at 96 px
# (IMAGE_SIZE). The Diffusion Policy resizes inside the model (96 px) with a small U-Net and 10 DDIM
# steps: about 1 s a batch-16 step on an idle core.
RECIPES: dict[str, tuple[str, ...]] = {
    "act": ("--policy.type=act", "--policy.dim_model=256", "--policy.dim_feedforward=1024",
            "--policy.n_encoder_layers=2", "--policy.chunk_size=20", "--policy.n_action_steps=10",
            "--policy.optimizer_lr=1e-4"),
    "diffusion": ("--policy.type=diffusion", "--policy.use_group_norm=true", "--policy.resize_shape=[96,96]",
                  "--policy.n_obs_steps=1", "--policy.horizon=16", "--policy.n_action_steps=8",
                  "--policy.drop_n_last_frames=8", "--policy.down_dims=[64,128,256]",
                  "--policy.noise_scheduler_type=DDIM", "--policy.num_inference_steps=10",
                  "--policy.optimizer_lr=3e-4", "--policy.scheduler_warmup_steps=100"),
}
# the size a recipe's dataset is exported at (frames resized down, the card resizing alike at inference;
# None: the demos' own size): ACT's ResNet-18 over two 256 px views cost about 48 s a batch-32 step here
IMAGE_SIZE: dict[str, int | None] = {"act": 96, "diffusion": None}
PREFIX = "lerobot:"
LOG_EVERY = 10
_LOSS = re.compile(r"\bloss:([-+0-9.eE]+|nan|inf)")


def recipe_of(train: str) -> str | None:
    """The recipe a variant's ``train`` names (``lerobot:act`` -> ``act``), None for a native one; an
    unknown recipe is an error naming the valid ones."""
    if not str(train).startswith(PREFIX):
        return None
    name = str(train)[len(PREFIX):]
    if name not in RECIPES:
        raise GdbenchError(f"train = {train!r}: no LeRobot recipe {name!r}; valid: "
                           f"{', '.join(PREFIX + r for r in RECIPES)}")
    return name


@dataclasses.dataclass(frozen=True)
class LeRobotTraining:
    """What one ``lerobot-train`` run is asked for (its options: the recipe's, :data:`RECIPES`)."""

    recipe: str
    steps: int
    batch: int
    seed: int
    device: str = "cpu"
    threads: int = 1

    def __post_init__(self) -> None:
        if self.recipe not in RECIPES:
            raise GdbenchError(f"no LeRobot recipe {self.recipe!r}; valid: {', '.join(RECIPES)}")
        for name in ("steps", "batch", "threads"):
            if int(getattr(self, name)) <= 0:
                raise GdbenchError(f"LeRobot training: {name} must be positive, got {getattr(self, name)!r}")

    def fixed(self) -> dict[str, Any]:
        """What a resumed or reused training must share with this one (steps may grow)."""
        return {"recipe": self.recipe, "batch": self.batch, "seed": self.seed,
                "recipe_options": list(RECIPES[self.recipe])}


def save_every(steps: int) -> int:
    """Checkpoint period: four checkpoints a training (at most 1000 steps apart), the last at the end."""
    return max(1, min(1000, -(-steps // 4)))


def log_every(steps: int) -> int:
    """lerobot-train's logging period: every LOG_EVERY steps (every step of a shorter training)."""
    return max(1, min(LOG_EVERY, steps))


def checkpoint_folder(ckpt: Path) -> Path:
    """The folder the ``lerobot`` card loads: the last checkpoint's ``pretrained_model``."""
    return Path(ckpt).joinpath(*LAST_CHECKPOINT)


def steps_done(ckpt: Path) -> int:
    """The step of the training's last saved checkpoint (0 when none was saved)."""
    f = checkpoint_folder(ckpt).parent / "training_state" / "training_step.json"
    if not f.is_file():
        return 0
    return int(json.loads(f.read_text())["step"])


def dataset_digest(dataset: Path) -> str:
    """sha256 over a LeRobot dataset's metadata files (info, stats, episodes, tasks): two exports of the
    same demos agree on it."""
    h = hashlib.sha256()
    meta = Path(dataset) / "meta"
    for f in sorted(p for p in meta.rglob("*") if p.is_file()):
        h.update(str(f.relative_to(meta)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def resized_from(dataset: Path) -> int | None:
    """The frame size a gdbench export resized its frames down from (None: stored as recorded)."""
    f = Path(dataset) / "meta" / "gdbench.json"
    size = json.loads(f.read_text()).get("resized_from") if f.is_file() else None
    return int(size) if size else None


def read_record(ckpt: Path) -> dict[str, Any] | None:
    f = Path(ckpt) / RECORD
    return json.loads(f.read_text()) if f.is_file() else None


def train_lerobot(training: LeRobotTraining, dataset: Path, ckpt: Path, data: list[dict[str, Any]],
                  code_commit: str | None = None, echo: Callable[[str], None] = print) -> Path:
    """Train (or resume, or reuse a finished) ``training`` on the LeRobot dataset ``dataset`` into
    ``ckpt``; ``data`` are the demo files' records (provenance). Returns the checkpoint folder."""
    ckpt = Path(ckpt)
    digest = dataset_digest(dataset)
    record = read_record(ckpt)
    if record is not None:
        if record.get("format") != FORMAT:
            raise GdbenchError(f"{ckpt / RECORD}: unknown format {record.get('format')!r}")
        asked = {**training.fixed(), "dataset_sha256": digest}
        had = {k: record.get(k) for k in asked}
        if had != asked:
            diff = ", ".join(f"{k}: {had[k]!r} there, {asked[k]!r} now" for k in asked if had[k] != asked[k])
            raise GdbenchError(f"{ckpt} was trained with another configuration ({diff}); delete it or choose "
                               f"another --out")
    done = steps_done(ckpt)
    if done >= training.steps:
        return checkpoint_folder(ckpt)
    out = ckpt / "lerobot"
    if done == 0 and out.exists():
        shutil.rmtree(out)  # a start that saved no checkpoint: nothing to resume
    ckpt.mkdir(parents=True, exist_ok=True)
    record = record or {"format": FORMAT, **training.fixed(), "dataset": str(dataset), "dataset_sha256": digest,
                        "input_size": resized_from(dataset), "data": data, "segments": []}
    cmd = _command(training, dataset, out, resume=done > 0)
    echo(f"  lerobot-train {training.recipe}: steps {done} -> {training.steps}, batch {training.batch}, "
         f"seed {training.seed}, {training.device}; log: {ckpt / 'train.log'}")
    t0 = time.time()
    with open(ckpt / "train.log", "a") as log:
        log.write(f"\n# gdbench: {' '.join(cmd)}\n")
        log.flush()
        env = {**child_env(), "OMP_NUM_THREADS": str(training.threads), "MKL_NUM_THREADS": str(training.threads)}
        proc = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, check=False)
    wall = time.time() - t0
    record["segments"] = [*record.get("segments", []),
                          {"from_step": done, "to_step": steps_done(ckpt), "log_every": log_every(training.steps),
                           "wall_time_s": round(wall, 3),
                           "exit_code": proc.returncode, "code_commit": code_commit, "device": training.device,
                           "threads": training.threads}]
    record["steps"] = training.steps
    (ckpt / RECORD).write_text(json.dumps(record, indent=1) + "\n")
    if proc.returncode != 0:
        tail = "".join((ckpt / "train.log").read_text().splitlines(keepends=True)[-15:])
        hint = f"; {SETUP_HINT}" if "No module named 'lerobot'" in tail else ""
        raise GdbenchError(f"lerobot-train ({training.recipe}) failed with exit code {proc.returncode} at step "
                           f"{steps_done(ckpt)} of {training.steps}{hint}; its last lines:\n{tail}")
    _prune(out)
    if steps_done(ckpt) < training.steps:
        raise GdbenchError(f"lerobot-train ({training.recipe}) ended at step {steps_done(ckpt)} of "
                           f"{training.steps} without an error; see {ckpt / 'train.log'}")
    return checkpoint_folder(ckpt)


def _command(training: LeRobotTraining, dataset: Path, out: Path, resume: bool) -> list[str]:
    train_bin = lerobot_python().parent / "lerobot-train"
    if not train_bin.is_file():
        raise PolicySetupError(f"LeRobot's interpreter has no lerobot-train ({train_bin}); {SETUP_HINT}")
    common = [f"--steps={training.steps}", f"--save_freq={save_every(training.steps)}",
              f"--log_freq={log_every(training.steps)}",
              "--wandb.enable=false", "--num_workers=0"]
    if resume:  # the checkpoint's own configuration; the steps may grow
        return [str(train_bin), f"--config_path={out.parent.joinpath(*LAST_CHECKPOINT)}",
                "--resume=true", *common]
    return [str(train_bin), f"--dataset.repo_id=gdbench/{Path(dataset).name}", f"--dataset.root={dataset}",
            "--dataset.video_backend=pyav", *RECIPES[training.recipe],
            f"--policy.device={training.device}", "--policy.push_to_hub=false",
            "--policy.pretrained_backbone_weights=null", f"--batch_size={training.batch}", f"--seed={training.seed}",
            f"--output_dir={out}", *common]


def _prune(out: Path) -> None:
    """Keep only the last numbered checkpoint (each holds the weights and the optimiser's state)."""
    root = out / "checkpoints"
    last = (root / "last").resolve() if (root / "last").exists() else None
    for d in root.iterdir() if root.is_dir() else ():
        if d.name != "last" and d.is_dir() and d.name.isdigit() and d.resolve() != last:
            shutil.rmtree(d)


def losses(log_text: str, segments: list[dict[str, Any]]) -> list[dict[str, float]]:
    """Each logged step's loss from lerobot-train's output: the k-th loss line of a segment that
    started at step s, logging every n steps, is step (s // n + k) * n (lerobot prints steps as 1K, ...)."""
    parts = log_text.split("\n# gdbench: ")[1:]
    out: list[dict[str, float]] = []
    for seg, text in zip(segments, parts, strict=False):
        every = int(seg.get("log_every", LOG_EVERY))
        base = int(seg.get("from_step", 0)) // every
        for k, m in enumerate(_LOSS.finditer(text), start=1):
            out.append({"step": (base + k) * every, "loss": float(m.group(1))})
    return out


def provenance(ckpt: Path) -> dict[str, Any]:
    """A LeRobot training's provenance, keyed as a native checkpoint's
    (:func:`gdbench.models.gaussiandream.provenance.provenance`): the weights' sha256 (the identity the
    ``lerobot`` card records), recipe, seed, commit, budget (steps, samples = steps x batch, wall time),
    device, data and losses."""
    ckpt = Path(ckpt)
    record = read_record(ckpt)
    if record is None:
        raise GdbenchError(f"{ckpt}: not a gdbench LeRobot training (no {RECORD})")
    folder = checkpoint_folder(ckpt)
    weights = folder / "model.safetensors"
    sha = sha256_files([weights]) if weights.is_file() else "unknown"  # the lerobot card's identity
    cfg_file = folder / "train_config.json"
    segments = list(record.get("segments", []))
    log = ckpt / "train.log"
    history = losses(log.read_text(), segments) if log.is_file() else []
    steps = steps_done(ckpt)
    tail = history[-50:]
    return {
        "checkpoint": str(folder), "checkpoint_sha256": sha, "variant": PREFIX + str(record.get("recipe")),
        "seed": record.get("seed"), "code_commit": (segments[-1].get("code_commit") if segments else None) or "unknown",
        "model_config": json.loads((folder / "config.json").read_text()) if (folder / "config.json").is_file() else {},
        "train_config": json.loads(cfg_file.read_text()) if cfg_file.is_file() else {},
        "action_steps": steps, "stage1_steps": 0, "steps": steps, "batch": record.get("batch"),
        "samples": steps * int(record.get("batch") or 0),
        "wall_time_s": round(sum(float(s.get("wall_time_s", 0)) for s in segments), 1),
        "device": segments[-1].get("device", "unknown") if segments else "unknown",
        "threads": segments[-1].get("threads", "unknown") if segments else "unknown",
        "eval_weights": "model.safetensors", "data": record.get("data", []),
        "dataset_sha256": record.get("dataset_sha256"), "input_size": record.get("input_size"),
        "final_losses": {"loss": sum(h["loss"] for h in tail) / len(tail)} if tail else {},
        "history": history,
    }
