"""Stage I / Stage II training of the native GaussianDream policy (``gdbench train``).

**Variants** (:data:`VARIANTS`, the rows of the paper's ablation and two floors):

- ``base``: the policy without Z (no queries, no TGE, no Gaussian decoder): the pi0.5 row;
- ``z``: Z tokens in the prefix, trained by the action loss alone (no decoder): what the queries
  add without any auxiliary objective;
- ``A`` .. ``D``, ``full``: Z with the paper's switches (:class:`Switches`): A current
  reconstruction only; B current + rendering + depth; C current + future + depth; D current +
  future + rendering; full all four;
- ``blind``: state and instruction only (no encoder, no image tokens): the floor that says how
  much of a success rate needs no vision at all.

**Row A's supervision.** The paper's current reconstruction is the rendered colour and depth of
the current Gaussians; with the rendering and depth branches ablated, what is left is the
decoder's colour map against the frame. The paper's appearance branch fuses the RGB frame
through a 7x7 conv; compared pixel for pixel with that same frame, the skip alone reproduces it
and Z gets almost no gradient, so row A would measure nothing. Without rendering the colour is
therefore predicted from Z's map alone (the appearance branch's frame input is zero): the current
frame has to pass through Z, which is what a current-reconstruction objective teaches. (Row C's
unrendered colour term is the same term.) With rendering (B, D, full) the frame skip stays, as in
the paper: the rendered image depends on the Gaussians' geometry (depth, scales, opacities),
which only Z determines. Rejected alternatives: depth as the current target is the Depth
Branch's signal (rows B, C), a target at another time step the Future Prediction's (C, D, full);
either would blur the rows the grid compares.

**Equal budgets.** ``steps`` are action-loss steps for every variant. A variant with a Gaussian
objective first runs Stage I, ``int(steps * stage1_fraction)`` steps of that objective alone
(growing the active horizons from 1 to all), *in addition*; Stage II then adds the action loss,
``L = L_act + lambda_GD L_GD``, for ``steps`` steps. Each stage has its own linear warmup and
cosine decay, so the action steps of every variant follow the same schedule, and the EMA of the
weights (0.999, warmed up as ``min(0.999, (1 + a) / (10 + a))`` from the first action step ``a = 0``)
averages the action stage only: evaluation uses the EMA weights of every variant
(``eval_weights``). AdamW, gradient clipping at 1.0. Every random draw (batches, augmentation,
flow-matching noise and times, horizon picks) comes from generators seeded by the config and
saved in the checkpoint, so ``--resume`` continues exactly: N steps in one go equal N/2, stop,
resume, N/2.

A checkpoint is a folder: ``model.safetensors`` (weights), ``ema.safetensors``,
``optimizer.safetensors`` (AdamW moments by parameter name), ``checkpoint.json``: model and
training config, normalisation statistics, ``step`` (done), ``total_steps`` (``steps`` + Stage I:
finished when equal), ``action_steps`` and ``stage1_steps`` (done), ``wall_time_s`` (training,
without data loading) and ``data_load_s``, ``device``, ``threads``, ``eval_weights``,
``code_commit`` (the commit that started the run; ``sessions`` each resume's), ``data`` (each demo
file's hash, demos used, sidecar hash, recorder and action noise), generator states and the
per-step loss ``history``. :func:`gdbench.models.gaussiandream.provenance.provenance` reads it.
"""

from __future__ import annotations

import base64
import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from gdbench.models.gaussiandream.config import GDConfig
from gdbench.models.gaussiandream.data import DataError, DemoData
from gdbench.models.gaussiandream.decoder import GaussianDecoder
from gdbench.models.gaussiandream.losses import LossWeights, Switches, gd_loss
from gdbench.models.gaussiandream.policy import GaussianDreamPolicyNet, tokenize
from gdbench.models.gaussiandream.provenance import (
    FORMAT,
    UNKNOWN,
    WEIGHT_FILES,
    data_records,
    demo_file_record,
    read_meta,
)

__all__ = ["VARIANTS", "WEIGHT_FILES", "TrainConfig", "Trainer", "VariantDef", "load_data", "read_meta", "train"]


@dataclass(frozen=True)
class VariantDef:
    """A trainable variant: Z tokens or not, the Gaussian objective's switches (all off: no
    decoder), image tokens or not."""

    z: bool
    switches: Switches
    images: bool = True
    about: str = ""


OFF = Switches(False, False, False, False)
# the paper's ablation rows (section 4.4), the base policy without Z, Z alone, and the blind floor
VARIANTS: dict[str, VariantDef] = {
    "full": VariantDef(True, Switches(True, True, True, True), about="the whole objective"),
    "A": VariantDef(True, Switches(current=True, future=False, render=False, depth=False),
                    about="current reconstruction (colour from Z)"),
    "B": VariantDef(True, Switches(current=True, future=False, render=True, depth=True),
                    about="current + rendering + depth"),
    "C": VariantDef(True, Switches(current=True, future=True, render=False, depth=True),
                    about="current + future + depth"),
    "D": VariantDef(True, Switches(current=True, future=True, render=True, depth=False),
                    about="current + future + rendering"),
    "base": VariantDef(False, OFF, about="no Z, no Gaussian decoder"),
    "z": VariantDef(True, OFF, about="Z tokens, action loss only"),
    "blind": VariantDef(False, OFF, images=False, about="state + instruction only"),
}
SWITCH_NAMES = {"Current Reconstruction": "current", "Future Prediction": "future", "Rendering Branch": "render",
                "Depth Branch": "depth"}


def switches_for(on: tuple[str, ...] | list[str]) -> Switches:
    """The training switches of an ablation variant whose ``on`` list names the paper's switches."""
    unknown = [n for n in on if n not in SWITCH_NAMES]
    if unknown:
        raise DataError(f"switch(es) {unknown} have no training counterpart; gdbench train knows "
                        f"{', '.join(SWITCH_NAMES)}")
    return Switches(**{field: name in on for name, field in SWITCH_NAMES.items()})


def variant_for(on: tuple[str, ...] | list[str]) -> str:
    """The variant whose switches an ablation spec's ``on`` list names: ``base`` for none (the
    policy without Z), else the paper's row with exactly those switches (``custom`` if none has)."""
    if not on:
        return "base"
    sw = switches_for(on)
    return next((name for name, v in VARIANTS.items() if v.z and v.images and v.switches == sw), "custom")


@dataclass(frozen=True)
class TrainConfig:
    variant: str = "full"
    steps: int = 3000  # action-loss steps (Stage I's come on top)
    # the recipe that learns on 2 CPU cores: batch 32 at 1e-3 took the base from 7% (batch 16, 3e-4, half
    # an epoch of noiseless demos) to about half of libero_object in 17 minutes (3 epochs of DART demos)
    batch: int = 32
    render_batch: int = 6  # samples of each batch that get the Gaussian objective (its cost is rendering)
    lr: float = 1e-3
    weight_decay: float = 0.01
    warmup: int = 100
    stage1_fraction: float = 0.25
    gd_weight: float = 0.5  # lambda_GD in Stage II
    clip: float = 1.0
    ema: float = 0.999
    seed: int = 0
    shift: int = 4  # random-shift augmentation of the input images (pixels)
    render_size: int = 24  # the decoder's 48 x 48 maps pooled 2 x 2
    render_radius: int = 2
    frame_stride: int = 1  # every K-th step of each demo is a sample (history and chunks at full rate)
    weights: LossWeights = field(default_factory=LossWeights)
    switches: Switches | None = None  # None: the variant's

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS and self.switches is None:
            raise ValueError(f"unknown variant {self.variant!r}; valid: {', '.join(VARIANTS)}")
        for name in ("steps", "batch", "render_batch", "render_size", "frame_stride"):
            if int(getattr(self, name)) <= 0:
                raise ValueError(f"TrainConfig.{name} must be positive, got {getattr(self, name)!r}")
        if not 0 <= self.stage1_fraction < 1:
            raise ValueError(f"stage1_fraction must be in [0, 1), got {self.stage1_fraction}")

    @property
    def use_prefix(self) -> bool:
        return VARIANTS[self.variant].z if self.variant in VARIANTS else True

    @property
    def use_images(self) -> bool:
        return VARIANTS[self.variant].images if self.variant in VARIANTS else True

    @property
    def active(self) -> Switches:
        return self.switches if self.switches is not None else VARIANTS[self.variant].switches

    @property
    def gd_on(self) -> bool:
        """A Gaussian decoder and objective (and so a Stage I)."""
        return self.use_prefix and self.active.any

    @property
    def stage1_steps(self) -> int:
        """Stage I's steps, run before the ``steps`` action-loss steps."""
        return int(self.steps * self.stage1_fraction) if self.gd_on else 0

    @property
    def total_steps(self) -> int:
        return self.steps + self.stage1_steps

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["switches"] = asdict(self.active)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        d = dict(d)
        w = dict(d.pop("weights", {}))
        if "horizons" in w:
            w["horizons"] = tuple(w["horizons"])
        sw = d.pop("switches", None)
        return cls(**d, weights=LossWeights(**w), switches=Switches(**sw) if sw else None)


class Trainer:
    """The model, decoder, optimiser, EMA and generators of one training run.

    ``code_commit``: the code that trains (``gdbench train`` passes the repository's commit; the
    models layer does not run git itself)."""

    def __init__(self, model_cfg: GDConfig, cfg: TrainConfig, data: DemoData, device: str = "cpu",
                 code_commit: str | None = None) -> None:
        self.cfg, self.data = cfg, data
        self.device = torch.device(device)
        self.model_cfg = replace(model_cfg, use_prefix=cfg.use_prefix, use_images=cfg.use_images)
        torch.manual_seed(cfg.seed)
        self.net = GaussianDreamPolicyNet(self.model_cfg)
        self.decoder = GaussianDecoder(self.model_cfg) if self.gd_on else None
        self.modules = nn.ModuleDict({"policy": self.net, **({"decoder": self.decoder} if self.decoder else {})})
        self.modules.to(self.device)
        decay = [p for n, p in self.modules.named_parameters() if p.ndim >= 2]
        no_decay = [p for n, p in self.modules.named_parameters() if p.ndim < 2]
        self.opt = torch.optim.AdamW([{"params": decay, "weight_decay": cfg.weight_decay},
                                      {"params": no_decay, "weight_decay": 0.0}], lr=cfg.lr)
        self.ema = {k: v.detach().clone() for k, v in self.net.state_dict().items()}
        self.step = 0
        self.torch_gen = torch.Generator().manual_seed(cfg.seed + 1)
        self.np_gen = np.random.default_rng(cfg.seed + 2)
        self.history: list[dict[str, float]] = []
        self.norm = {k: torch.as_tensor(v, dtype=torch.float32) for k, v in data.norm.items()}
        self.prompts = tokenize(data.instructions, self.model_cfg.prompt_tokens)  # per demo, once
        dev = self.device
        self.K_map = None if data.K_map is None else torch.as_tensor(data.K_map, dtype=torch.float32, device=dev)
        self.K_render = None if data.K_render is None else torch.as_tensor(data.K_render, dtype=torch.float32,
                                                                           device=dev)
        # provenance: what this run trains on and with, recorded in every checkpoint.json
        t0 = time.perf_counter()
        self.data_records = [demo_file_record(f.path, f.demos, f.sidecars) for f in data.files]
        self.data_load_s = data.load_seconds + (time.perf_counter() - t0)  # this session's; load() adds earlier ones
        self.code_commit = self.session_commit = code_commit or UNKNOWN
        self.sessions: list[dict[str, Any]] = []  # the earlier sessions (resume)
        self.session_from, self.started = 0, time.strftime("%Y-%m-%dT%H:%M:%S")
        self.wall_before = 0.0  # training seconds of earlier sessions (resume)
        self.session_start = time.perf_counter()

    @property
    def gd_on(self) -> bool:
        return self.cfg.gd_on

    def lr_at(self, step: int) -> float:
        """Linear warmup then cosine decay, once over Stage I and once over the action steps."""
        c = self.cfg
        s1 = c.stage1_steps
        local, span = (step, s1) if step < s1 else (step - s1, c.steps)
        if local < c.warmup:
            return c.lr * (local + 1) / c.warmup
        progress = (local - c.warmup) / max(1, span - c.warmup)
        return c.lr * 0.5 * (1 + math.cos(math.pi * min(progress, 1.0)))

    def active_horizons(self, step: int) -> int:
        """The horizon curriculum: 1 .. all over Stage I, all in Stage II."""
        h = self.model_cfg.horizons
        s1 = self.cfg.stage1_steps
        return h if step >= s1 else min(h, 1 + int(h * step / max(1, s1)))

    # ------------------------------------------------------------------ one step
    def tensors(self, b: dict[str, Any], targets: bool) -> dict[str, torch.Tensor]:
        """A batch's arrays as tensors on the device (pinned and copied asynchronously to a GPU)."""
        def img(a: np.ndarray) -> torch.Tensor:  # (..., H, W, 3) uint8 -> (..., 3, H, W) in [0, 1]
            return torch.from_numpy(np.ascontiguousarray(a)).movedim(-1, -3)

        n = self.norm
        out = {"frames": img(b["frames"]), "wrist": img(b["wrist"]),
               "state": (torch.from_numpy(b["state"]) - n["state_mean"]) / n["state_std"],
               "actions": (torch.from_numpy(b["actions"]) - n["action_mean"]) / n["action_std"],
               "prompt": self.prompts[torch.from_numpy(np.asarray(b["demo"]))]}
        images = {"frames", "wrist"}
        if targets:
            out.update({"rgb_cur": img(b["rgb_cur"]), "rgb_r": img(b["rgb_r"]), "rgb_fut": img(b["rgb_fut"])})
            images |= {"rgb_cur", "rgb_r", "rgb_fut"}
            for k in ("depth_r", "depth_m", "depth_fut", "flow3d", "flow_mask", "horizon_ok"):
                out[k] = torch.from_numpy(np.ascontiguousarray(b[k]))
            out["flow3d"] = out["flow3d"].movedim(-1, -3)
        cuda = self.device.type == "cuda"
        moved = {k: (v.pin_memory().to(self.device, non_blocking=True) if cuda else v.to(self.device))
                 for k, v in out.items()}
        for k in images:  # uint8 over the bus, floats on the device
            moved[k] = moved[k].float() / 255.0
        return moved

    def train_step(self) -> dict[str, float]:
        c, mc = self.cfg, self.model_cfg
        step = self.step
        stage1 = step < c.stage1_steps
        rows = self.np_gen.integers(0, len(self.data), size=c.batch)
        # the samples with the Gaussian objective see unshifted frames (their targets are the frame)
        k = min(c.render_batch, c.batch) if self.gd_on else 0
        images = mc.use_images
        t = self.tensors(self.data.batch(rows[:k], mc.chunk, mc.history, mc.horizons, self.np_gen, 0, True,
                                         mc.velocity_scale / mc.horizons), True) if k else {}
        b = self.tensors(self.data.batch(rows[k:], mc.chunk, mc.history, mc.horizons, self.np_gen, c.shift, False,
                                         images=images), False) if k < c.batch else {}
        inputs = {n: torch.cat([x[n] for x in (t, b) if x]) for n in ("frames", "wrist", "state", "actions", "prompt")}
        for g in self.opt.param_groups:
            g["lr"] = self.lr_at(step)
        self.modules.train()
        prefix, mask, z = self.net.encode(inputs["frames"], inputs["wrist"], inputs["state"], inputs["prompt"])
        logs: dict[str, float] = {}
        loss = prefix.sum() * 0.0
        if not stage1:
            act = self.net.action_loss(inputs["actions"], prefix, mask, self.torch_gen)
            loss = loss + act
            logs["action"] = float(act.detach())
        if k and self.decoder is not None and z is not None:
            hz = self.active_horizons(step)
            # the frame skip of the appearance branch only when rendering (row A: colour from Z; module docstring)
            maps = self.decoder(z[:k], t["rgb_cur"] if c.active.render else None, hz if c.active.future else 1)
            gd, terms = gd_loss(maps, t, self.K_map, self.K_render, c.active, c.weights,  # type: ignore[arg-type]
                                hz, self.torch_gen, c.render_radius)
            loss = loss + (gd if stage1 else c.gd_weight * gd)
            logs.update({"gd": float(gd.detach()), **terms})
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        logs["grad_norm"] = float(nn.utils.clip_grad_norm_(self.modules.parameters(), c.clip))
        self.opt.step()
        a = step - c.stage1_steps if not stage1 else step  # the EMA starts again with the action steps
        decay = min(c.ema, (1 + a) / (10 + a))  # the usual warm-up, so short runs are not averaged
        with torch.no_grad():                     # with their first, untrained weights
            for name, v in self.net.state_dict().items():
                if v.dtype.is_floating_point:
                    self.ema[name].mul_(decay).add_(v.detach(), alpha=1 - decay)
                else:
                    self.ema[name].copy_(v)
        self.step += 1
        logs.update({"step": float(self.step), "loss": float(loss.detach()), "lr": self.lr_at(step),
                     "stage": 1.0 if stage1 else 2.0})
        self.history.append(logs)
        return logs

    # ------------------------------------------------------------------ checkpoints
    def record(self) -> dict[str, Any]:
        """The budget, time and provenance fields of ``checkpoint.json`` (module docstring)."""
        s1 = self.cfg.stage1_steps
        return {"total_steps": self.cfg.total_steps, "action_steps": max(0, self.step - s1),
                "stage1_steps": min(self.step, s1),
                "wall_time_s": round(self.wall_before + time.perf_counter() - self.session_start, 3),
                "data_load_s": round(self.data_load_s, 3), "device": str(self.device),
                "threads": torch.get_num_threads(), "eval_weights": "ema", "code_commit": self.code_commit,
                "sessions": [*self.sessions, self.session()], "data": self.data_records}

    def session(self) -> dict[str, Any]:
        """This session (a run and each resume is one): its code, device and threads, first step."""
        return {"code_commit": self.session_commit, "device": str(self.device), "threads": torch.get_num_threads(),
                "from_step": self.session_from, "started": self.started}

    def save(self, out: Path) -> None:
        from safetensors.torch import save_file

        out.mkdir(parents=True, exist_ok=True)
        tmp = out / ".partial"
        tmp.mkdir(exist_ok=True)
        stamp = {"step": str(self.step)}  # checked against checkpoint.json when loading
        save_file({k: v.detach().cpu().contiguous() for k, v in self.modules.state_dict().items()},
                  tmp / "model.safetensors", metadata=stamp)
        save_file({k: v.cpu().contiguous() for k, v in self.ema.items()}, tmp / "ema.safetensors", metadata=stamp)
        names = {id(p): n for n, p in self.modules.named_parameters()}
        opt: dict[str, torch.Tensor] = {}
        steps: dict[str, float] = {}
        for group in self.opt.param_groups:
            for p in group["params"]:
                st = self.opt.state.get(p)
                if st:
                    opt[f"{names[id(p)]}.exp_avg"] = st["exp_avg"].cpu().contiguous()
                    opt[f"{names[id(p)]}.exp_avg_sq"] = st["exp_avg_sq"].cpu().contiguous()
                    steps[names[id(p)]] = float(st["step"])
        save_file(opt, tmp / "optimizer.safetensors", metadata=stamp)
        meta = {"format": FORMAT, "model": self.model_cfg.to_dict(), "train": self.cfg.to_dict(),
                "step": self.step, **self.record(), "norm": {k: v.tolist() for k, v in self.norm.items()},
                "intrinsics": {"map": None if self.K_map is None else self.K_map.tolist(),
                               "render": None if self.K_render is None else self.K_render.tolist()},
                "generators": {"torch": base64.b64encode(self.torch_gen.get_state().numpy().tobytes()).decode(),
                               "numpy": self.np_gen.bit_generator.state},
                "optimizer_steps": steps, "samples": len(self.data), "history": self.history,
                # the frame size of the demos (resized to the model's image_size): what inference asks for
                "input_size": self.data.input_size or self.model_cfg.image_size,
                "saved": time.strftime("%Y-%m-%dT%H:%M:%S")}
        (tmp / "checkpoint.json").write_text(json.dumps(meta, indent=1, default=_jsonable))
        for name in (*WEIGHT_FILES, "checkpoint.json"):  # each file whole, the step last
            (tmp / name).replace(out / name)
        tmp.rmdir()

    def load(self, ckpt: Path) -> None:
        from safetensors import safe_open
        from safetensors.torch import load_file

        meta = read_meta(ckpt)
        if "total_steps" not in meta and self.cfg.stage1_steps:
            raise DataError(f"{ckpt} was trained when Stage I's steps counted against the action steps; it cannot "
                            f"resume exactly under the equal budgets. Train it again into another --out")
        for name in WEIGHT_FILES:
            with safe_open(str(ckpt / name), framework="pt") as sf:
                step = (sf.metadata() or {}).get("step")
            if step != str(meta["step"]):
                raise DataError(f"{ckpt}: {name} is from step {step}, checkpoint.json from step {meta['step']} "
                                f"(interrupted while saving); delete the folder or restore a complete copy")
        sources = ", ".join(f"{d['file']} ({d['demos']} demos)" for d in data_records(meta))
        if int(meta.get("samples", len(self.data))) != len(self.data):
            raise DataError(f"{ckpt} was trained on {meta['samples']} samples ({sources}); "
                            f"--data now gives {len(self.data)}: resuming exactly needs the same demos")
        then = [(d["sha256"], d["demos"]) for d in data_records(meta)]
        now = [(d["sha256"], d["demos"]) for d in self.data_records]
        if all(h != UNKNOWN for h, _ in then) and then != now:
            raise DataError(f"{ckpt} was trained on other demo files than --data holds now (their sha256 differ; "
                            f"it was trained on {sources}): resuming exactly needs the same demos")
        dev = str(self.device)
        self.modules.load_state_dict(load_file(ckpt / "model.safetensors", device=dev))
        self.ema = load_file(ckpt / "ema.safetensors", device=dev)
        opt = load_file(ckpt / "optimizer.safetensors", device=dev)
        for n, p in self.modules.named_parameters():
            if f"{n}.exp_avg" in opt:
                self.opt.state[p] = {"step": torch.tensor(meta["optimizer_steps"][n]),
                                     "exp_avg": opt[f"{n}.exp_avg"], "exp_avg_sq": opt[f"{n}.exp_avg_sq"]}
        self.step = int(meta["step"])
        self.norm = {k: torch.tensor(v, dtype=torch.float32) for k, v in meta["norm"].items()}
        self.torch_gen.set_state(torch.frombuffer(bytearray(base64.b64decode(meta["generators"]["torch"])),
                                                  dtype=torch.uint8))
        self.np_gen.bit_generator.state = meta["generators"]["numpy"]
        self.history = list(meta.get("history", []))
        self.code_commit = str(meta.get("code_commit") or UNKNOWN)  # the commit that started the run
        self.sessions = list(meta.get("sessions", []))
        self.session_from = self.step
        self.wall_before = float(meta.get("wall_time_s", 0.0))
        self.data_load_s += float(meta.get("data_load_s", 0.0))
        self.session_start = time.perf_counter()


def _jsonable(o: Any) -> Any:
    if isinstance(o, np.ndarray | np.generic):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def load_data(data_dir: Path, model_cfg: GDConfig, cfg: TrainConfig, tasks: tuple[str, ...] = (),
              max_demos: int | None = None) -> DemoData:
    return DemoData(data_dir, model_cfg.image_size, model_cfg.map_size, cfg.render_size, cfg.gd_on, tasks,
                    max_demos, frame_stride=cfg.frame_stride, horizons=model_cfg.horizons,
                    max_flow=model_cfg.velocity_scale / model_cfg.horizons)


def train(data_dir: Path, out: Path, model_cfg: GDConfig, cfg: TrainConfig, resume: bool = False,
          checkpoint_every: int = 200, tasks: tuple[str, ...] = (), max_demos: int | None = None,
          progress: Callable[[dict[str, float]], None] | None = None, device: str = "cpu",
          code_commit: str | None = None) -> Trainer:
    """Train (or resume) into ``out``: ``cfg.steps`` action-loss steps after the variant's Stage I
    (``cfg.total_steps`` in all); a checkpoint every ``checkpoint_every`` steps and at the end.
    ``device``: ``cpu``, ``cuda[:N]`` or ``mps`` (checked by the CLI); the random draws stay on the
    CPU, so a run's batches do not depend on the device. ``code_commit``: recorded as provenance."""
    if resume:
        meta = read_meta(out)
        model_cfg, cfg = GDConfig.from_dict(meta["model"]), TrainConfig.from_dict(meta["train"])
    elif (out / "checkpoint.json").exists():
        raise DataError(f"{out} already holds a checkpoint; pass --resume to continue it or choose another --out")
    data = load_data(data_dir, model_cfg, cfg, tasks, max_demos)
    tr = Trainer(model_cfg, cfg, data, device, code_commit)
    if resume:
        tr.load(out)
    tr.session_start = time.perf_counter()  # training time from here (the data is loaded)
    while tr.step < cfg.total_steps:
        logs = tr.train_step()
        if progress is not None:
            progress(logs)
        if tr.step % checkpoint_every == 0 or tr.step == cfg.total_steps:
            tr.save(out)
    return tr
