"""What a native GaussianDream checkpoint is and where it came from, without torch.

:func:`provenance` reads a checkpoint folder (``gdbench train``) and answers one dict that a
report can print beside a grid and plot: the checkpoint's hash, its variant and seed, the code
commit that trained it, the model and training configs, the budget it got (action-loss steps and
the Stage I steps before them), its wall time and device, the weights evaluation uses, the demo
files it trained on (each file's hash, demo count, sidecar hash, the code that recorded it and
the action noise it was recorded with), the final losses and the per-step loss history.

Training records what is only knowable then (the commit, the data hashes, the wall time) in
``checkpoint.json``; a checkpoint written before gdbench recorded a field answers ``"unknown"``
for it. Only the standard library (and h5py, lazily, to read a demo file's attributes) is used,
so report code can call this on a machine without the native extra.

The checkpoint hash is the sha256 of the weight files' bytes, read in the fixed order of
:data:`WEIGHT_FILES` (online weights with the decoder, the EMA weights evaluation uses, the
optimiser moments): two checkpoints with equal hashes resume and evaluate identically.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path
from typing import Any

from gdbench.errors import DataError

FORMAT = "gdbench-gaussiandream/1"
WEIGHT_FILES = ("model.safetensors", "ema.safetensors", "optimizer.safetensors")
UNKNOWN = "unknown"
UNRECORDED_BY = "unknown (recorded before gdbench recorded it)"
FINAL_WINDOW = 50  # final_losses: the mean of the last this many logged steps
NOT_LOSSES = frozenset({"step", "lr", "stage", "grad_norm"})  # logged per step, not loss terms
_CHUNK = 1 << 20


def read_meta(ckpt: Path | str) -> dict[str, Any]:
    """A checkpoint's ``checkpoint.json`` (a clear error if the folder is not a checkpoint)."""
    f = Path(ckpt) / "checkpoint.json"
    if not f.is_file():
        raise DataError(f"{ckpt}: not a gdbench GaussianDream checkpoint (no checkpoint.json)")
    meta: dict[str, Any] = json.loads(f.read_text())
    if meta.get("format") != FORMAT:
        raise DataError(f"{ckpt}: unknown checkpoint format {meta.get('format')!r}")
    return meta


def sha256_files(paths: list[Path] | tuple[Path, ...]) -> str:
    """One sha256 over the bytes of ``paths`` in the given order."""
    h = hashlib.sha256()
    for p in paths:
        with open(p, "rb") as f:
            while block := f.read(_CHUNK):
                h.update(block)
    return h.hexdigest()


def checkpoint_sha256(ckpt: Path | str) -> str:
    """The sha256 over a checkpoint's weight files in :data:`WEIGHT_FILES` order (``"unknown"`` if one
    is missing)."""
    files = [Path(ckpt) / n for n in WEIGHT_FILES]
    return sha256_files(files) if all(f.is_file() for f in files) else UNKNOWN


def sidecars_of(demo_file: Path) -> Path:
    return demo_file.with_suffix(".sidecars.hdf5")


def demo_file_record(demo_file: Path, demos: int, with_sidecars: bool) -> dict[str, Any]:
    """What training records of one demo file it reads: its hash, the demos it uses, its sidecars'
    hash (None when none are read), who recorded it, with what action noise and under which
    perturbations (``gdbench demos --perturb``)."""
    import h5py

    with h5py.File(demo_file, "r") as f:
        attrs = f["data"].attrs if "data" in f else {}
        recorded_by = str(attrs["recorded_by"]) if "recorded_by" in attrs else UNRECORDED_BY
        noise = float(attrs["action_noise"]) if "action_noise" in attrs else 0.0
        perturbed = json.loads(str(attrs["perturbations"])) if "perturbations" in attrs else []
    side = sidecars_of(demo_file)
    return {"file": str(demo_file), "sha256": sha256_files([demo_file]), "demos": int(demos),
            "sidecars_sha256": sha256_files([side]) if with_sidecars else None,
            "recorded_by": recorded_by, "action_noise": noise, "perturbations": perturbed}


_OLD_SOURCE = re.compile(r"^(?P<file>.*) \((?P<n>\d+) demos\)$")


def data_records(meta: dict[str, Any]) -> list[dict[str, Any]]:
    """The demo files of a checkpoint, as :func:`demo_file_record` gives them; a checkpoint from before
    the hashes were recorded lists its sources as ``"<file> (<n> demos)"`` and answers ``unknown``."""
    out = []
    for d in meta.get("data", []):
        if isinstance(d, dict):
            out.append(d)
            continue
        m = _OLD_SOURCE.match(str(d))
        out.append({"file": m["file"] if m else str(d), "sha256": UNKNOWN, "demos": int(m["n"]) if m else UNKNOWN,
                    "sidecars_sha256": UNKNOWN, "recorded_by": UNRECORDED_BY, "action_noise": UNKNOWN})
    return out


def final_losses(history: list[dict[str, float]], window: int = FINAL_WINDOW) -> dict[str, float]:
    """Each loss term's mean over the last ``window`` steps that logged it."""
    last = history[-window:]
    terms = dict.fromkeys(k for h in last for k in h if k not in NOT_LOSSES)
    out = {}
    for k in terms:
        vals = [float(h[k]) for h in last if k in h]
        out[k] = sum(vals) / len(vals)
    return out


def _samples(steps: Any, batch: Any) -> Any:
    """Action-loss samples seen (steps x batch; Stage I's samples come on top), the budget a grid holds
    equal across policies."""
    return int(steps) * int(batch) if isinstance(steps, int) and isinstance(batch, int) else UNKNOWN


def provenance(ckpt: Path) -> dict[str, Any]:
    """A checkpoint's provenance (keys as this module's docstring lists them; ``"unknown"`` where the
    checkpoint predates the record)."""
    ckpt = Path(ckpt)
    meta = read_meta(ckpt)
    train = meta.get("train", {})
    history = list(meta.get("history", []))
    return {
        "checkpoint": str(ckpt),
        "checkpoint_sha256": checkpoint_sha256(ckpt),
        "variant": train.get("variant", UNKNOWN),
        "seed": train.get("seed", UNKNOWN),
        "code_commit": meta.get("code_commit") or UNKNOWN,
        "model_config": meta.get("model", {}),
        "train_config": train,
        "action_steps": meta.get("action_steps", UNKNOWN),
        "stage1_steps": meta.get("stage1_steps", UNKNOWN),
        "steps": meta.get("step", UNKNOWN),
        "batch": train.get("batch", UNKNOWN),
        "samples": _samples(meta.get("action_steps"), train.get("batch")),
        "wall_time_s": meta.get("wall_time_s", UNKNOWN),
        "data_load_s": meta.get("data_load_s", UNKNOWN),
        "device": meta.get("device", UNKNOWN),
        "threads": meta.get("threads", UNKNOWN),
        "eval_weights": meta.get("eval_weights", UNKNOWN),
        "data": data_records(meta),
        "final_losses": final_losses(history),
        "history": history,
    }
