"""Stage I / Stage II training of the native GaussianDream policy (``gdbench train``).

Stage I (the first ``stage1_fraction`` of the steps) trains the representation path (encoder,
queries and TGE, prefix transformer, Gaussian decoder) on the Gaussian objective alone, growing
the active horizons from 1 to all; Stage II adds the action loss: ``L = L_act + lambda_GD L_GD``.
The base variant (no Z) has no Gaussian objective and trains the action loss throughout.
AdamW with linear warmup then cosine decay, gradient clipping at 1.0, an EMA of the weights
(0.999, warmed up as ``min(0.999, (1 + step) / (10 + step))``) that inference uses. Every random draw (batches, augmentation, flow-matching noise and
times, horizon picks) comes from generators seeded by the config and saved in the checkpoint, so
``--resume`` continues exactly: N steps in one go equal N/2, stop, resume, N/2.

A checkpoint is a folder: ``model.safetensors`` (weights), ``ema.safetensors``,
``optimizer.safetensors`` (AdamW moments by parameter name), ``checkpoint.json`` (model and
training config, normalisation statistics, step, generator states, data sources, loss history).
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

# the paper's ablation rows (section 4.4) and the base policy without the prefix
VARIANTS: dict[str, tuple[bool, Switches]] = {
    "full": (True, Switches(True, True, True, True)),
    "A": (True, Switches(current=True, future=False, render=False, depth=False)),
    "B": (True, Switches(current=True, future=False, render=True, depth=True)),
    "C": (True, Switches(current=True, future=True, render=False, depth=True)),
    "D": (True, Switches(current=True, future=True, render=True, depth=False)),
    "base": (False, Switches(False, False, False, False)),
}
WEIGHT_FILES = ("model.safetensors", "ema.safetensors", "optimizer.safetensors")
SWITCH_NAMES = {"Current Reconstruction": "current", "Future Prediction": "future", "Rendering Branch": "render",
                "Depth Branch": "depth"}


def switches_for(on: tuple[str, ...] | list[str]) -> Switches:
    """The training switches of an ablation variant whose ``on`` list names the paper's switches."""
    unknown = [n for n in on if n not in SWITCH_NAMES]
    if unknown:
        raise DataError(f"switch(es) {unknown} have no training counterpart; gdbench train knows "
                        f"{', '.join(SWITCH_NAMES)}")
    return Switches(**{field: name in on for name, field in SWITCH_NAMES.items()})


@dataclass(frozen=True)
class TrainConfig:
    variant: str = "full"
    steps: int = 2000
    batch: int = 16
    render_batch: int = 6  # samples of each batch that get the Gaussian objective (its cost is rendering)
    lr: float = 3e-4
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
    weights: LossWeights = field(default_factory=LossWeights)
    switches: Switches | None = None  # None: the variant's

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS and self.switches is None:
            raise ValueError(f"unknown variant {self.variant!r}; valid: {', '.join(VARIANTS)}")
        for name in ("steps", "batch", "render_batch", "render_size"):
            if int(getattr(self, name)) <= 0:
                raise ValueError(f"TrainConfig.{name} must be positive, got {getattr(self, name)!r}")
        if not 0 <= self.stage1_fraction < 1:
            raise ValueError(f"stage1_fraction must be in [0, 1), got {self.stage1_fraction}")

    @property
    def use_prefix(self) -> bool:
        return VARIANTS[self.variant][0] if self.variant in VARIANTS else True

    @property
    def active(self) -> Switches:
        return self.switches if self.switches is not None else VARIANTS[self.variant][1]

    @property
    def stage1_steps(self) -> int:
        return int(self.steps * self.stage1_fraction) if self.use_prefix and self.active.any else 0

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
    """The model, decoder, optimiser, EMA and generators of one training run."""

    def __init__(self, model_cfg: GDConfig, cfg: TrainConfig, data: DemoData, device: str = "cpu") -> None:
        self.cfg, self.data = cfg, data
        self.device = torch.device(device)
        self.model_cfg = replace(model_cfg, use_prefix=cfg.use_prefix)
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
        dev = self.device
        self.K_map = None if data.K_map is None else torch.as_tensor(data.K_map, dtype=torch.float32, device=dev)
        self.K_render = None if data.K_render is None else torch.as_tensor(data.K_render, dtype=torch.float32,
                                                                           device=dev)

    @property
    def gd_on(self) -> bool:
        return self.cfg.use_prefix and self.cfg.active.any

    def lr_at(self, step: int) -> float:
        c = self.cfg
        if step < c.warmup:
            return c.lr * (step + 1) / c.warmup
        progress = (step - c.warmup) / max(1, c.steps - c.warmup)
        return c.lr * 0.5 * (1 + math.cos(math.pi * min(progress, 1.0)))

    def active_horizons(self, step: int) -> int:
        """The horizon curriculum: 1 .. all over Stage I, all in Stage II."""
        h = self.model_cfg.horizons
        s1 = self.cfg.stage1_steps
        return h if step >= s1 else min(h, 1 + int(h * step / max(1, s1)))

    # ------------------------------------------------------------------ one step
    def tensors(self, b: dict[str, Any], targets: bool) -> dict[str, torch.Tensor]:
        def img(a: np.ndarray) -> torch.Tensor:  # (..., H, W, 3) uint8 -> (..., 3, H, W) in [0, 1]
            return torch.from_numpy(np.ascontiguousarray(a)).movedim(-1, -3).float() / 255.0

        n = self.norm
        out = {"frames": img(b["frames"]), "wrist": img(b["wrist"]),
               "state": (torch.from_numpy(b["state"]) - n["state_mean"]) / n["state_std"],
               "actions": (torch.from_numpy(b["actions"]) - n["action_mean"]) / n["action_std"],
               "prompt": tokenize(list(b["prompt"]), self.model_cfg.prompt_tokens)}
        if targets:
            out.update({"rgb_cur": img(b["rgb_cur"]), "rgb_r": img(b["rgb_r"]), "rgb_fut": img(b["rgb_fut"])})
            for k in ("depth_r", "depth_m", "depth_fut", "flow3d", "flow_mask", "horizon_ok"):
                out[k] = torch.from_numpy(np.ascontiguousarray(b[k]))
            out["flow3d"] = out["flow3d"].movedim(-1, -3)
        return {k: v.to(self.device) for k, v in out.items()}

    def train_step(self) -> dict[str, float]:
        c, mc = self.cfg, self.model_cfg
        step = self.step
        stage1 = step < c.stage1_steps
        rows = self.np_gen.integers(0, len(self.data), size=c.batch)
        # the samples with the Gaussian objective see unshifted frames (their targets are the frame)
        k = min(c.render_batch, c.batch) if self.gd_on else 0
        t = self.tensors(self.data.batch(rows[:k], mc.chunk, mc.history, mc.horizons, self.np_gen, 0, True,
                                         mc.velocity_scale / mc.horizons), True) if k else {}
        b = self.tensors(self.data.batch(rows[k:], mc.chunk, mc.history, mc.horizons, self.np_gen, c.shift, False),
                         False) if k < c.batch else {}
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
            maps = self.decoder(z[:k], t["rgb_cur"], hz if c.active.future else 1)
            gd, terms = gd_loss(maps, t, self.K_map, self.K_render, c.active, c.weights,  # type: ignore[arg-type]
                                hz, self.torch_gen, c.render_radius)
            loss = loss + (gd if stage1 else c.gd_weight * gd)
            logs.update({"gd": float(gd.detach()), **terms})
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        logs["grad_norm"] = float(nn.utils.clip_grad_norm_(self.modules.parameters(), c.clip))
        self.opt.step()
        decay = min(c.ema, (1 + step) / (10 + step))  # the usual warm-up, so short runs are not averaged
        with torch.no_grad():                           # with their first, untrained weights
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
        meta = {"format": "gdbench-gaussiandream/1", "model": self.model_cfg.to_dict(), "train": self.cfg.to_dict(),
                "step": self.step, "norm": {k: v.tolist() for k, v in self.norm.items()},
                "intrinsics": {"map": None if self.K_map is None else self.K_map.tolist(),
                               "render": None if self.K_render is None else self.K_render.tolist()},
                "generators": {"torch": base64.b64encode(self.torch_gen.get_state().numpy().tobytes()).decode(),
                               "numpy": self.np_gen.bit_generator.state},
                "optimizer_steps": steps, "data": self.data.sources, "samples": len(self.data),
                "history": self.history,
                "saved": time.strftime("%Y-%m-%dT%H:%M:%S")}
        (tmp / "checkpoint.json").write_text(json.dumps(meta, indent=1, default=_jsonable))
        for name in (*WEIGHT_FILES, "checkpoint.json"):  # each file whole, the step last
            (tmp / name).replace(out / name)
        tmp.rmdir()

    def load(self, ckpt: Path) -> None:
        from safetensors import safe_open
        from safetensors.torch import load_file

        meta = read_meta(ckpt)
        for name in WEIGHT_FILES:
            with safe_open(str(ckpt / name), framework="pt") as sf:
                step = (sf.metadata() or {}).get("step")
            if step != str(meta["step"]):
                raise DataError(f"{ckpt}: {name} is from step {step}, checkpoint.json from step {meta['step']} "
                                f"(interrupted while saving); delete the folder or restore a complete copy")
        if int(meta.get("samples", len(self.data))) != len(self.data):
            raise DataError(f"{ckpt} was trained on {meta['samples']} samples ({', '.join(meta['data'])}); "
                            f"--data now gives {len(self.data)}: resuming exactly needs the same demos")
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


def _jsonable(o: Any) -> Any:
    if isinstance(o, np.ndarray | np.generic):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def read_meta(ckpt: Path) -> dict[str, Any]:
    f = Path(ckpt) / "checkpoint.json"
    if not f.is_file():
        raise DataError(f"{ckpt}: not a gdbench GaussianDream checkpoint (no checkpoint.json)")
    meta = json.loads(f.read_text())
    if meta.get("format") != "gdbench-gaussiandream/1":
        raise DataError(f"{ckpt}: unknown checkpoint format {meta.get('format')!r}")
    return meta


def load_data(data_dir: Path, model_cfg: GDConfig, cfg: TrainConfig, tasks: tuple[str, ...] = (),
              max_demos: int | None = None) -> DemoData:
    needs_targets = cfg.use_prefix and cfg.active.any
    return DemoData(data_dir, model_cfg.image_size, model_cfg.map_size, cfg.render_size, needs_targets, tasks,
                    max_demos)


def train(data_dir: Path, out: Path, model_cfg: GDConfig, cfg: TrainConfig, resume: bool = False,
          checkpoint_every: int = 200, tasks: tuple[str, ...] = (), max_demos: int | None = None,
          progress: Callable[[dict[str, float]], None] | None = None, device: str = "cpu") -> Trainer:
    """Train (or resume) into ``out``; a checkpoint every ``checkpoint_every`` steps and at the end.
    ``device``: ``cpu`` or a CUDA device (the paper's scale); the random draws stay on the CPU."""
    if resume:
        meta = read_meta(out)
        model_cfg, cfg = GDConfig.from_dict(meta["model"]), TrainConfig.from_dict(meta["train"])
    elif (out / "checkpoint.json").exists():
        raise DataError(f"{out} already holds a checkpoint; pass --resume to continue it or choose another --out")
    data = load_data(data_dir, model_cfg, cfg, tasks, max_demos)
    tr = Trainer(model_cfg, cfg, data, device)
    if resume:
        tr.load(out)
    while tr.step < cfg.steps:
        logs = tr.train_step()
        if progress is not None:
            progress(logs)
        if tr.step % checkpoint_every == 0 or tr.step == cfg.steps:
            tr.save(out)
    return tr
