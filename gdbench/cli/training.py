"""``gdbench demos``, ``gdbench export-lerobot``, ``gdbench sidecars`` and ``gdbench train``: data and the native
model."""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path
from typing import Any

import click

from gdbench.cli.base import cli, positive

# samples a training step sees, for every variant of a grid alike: the native trainer's TrainConfig.batch
# (its CPU recipe), and so lerobot-train's --batch_size (tests/lerobot/test_ablate_lerobot.py checks they agree)
DEFAULT_BATCH = 32


@cli.command()
@click.option("--suite", "suite_name", required=True, help="Suite whose tasks to demonstrate.")
@click.option("--task", "tasks", multiple=True, help="Only these tasks (repeatable; default: all).")
@click.option("--episodes", type=int, default=50, show_default=True, callback=positive,
              help="Successful demos per task.")
@click.option("--image-size", type=int, callback=positive,
              help="Render size (default: the suite's protocol size where it fixes one, 256 on the official "
                   "LIBERO suites; else 96, the small native model's input size; it must match the model's).")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Folder for <suite>/<task>.hdf5.")
@click.option("--format", "fmt", type=click.Choice(["hdf5", "lerobot"]), default="hdf5", show_default=True,
              help="lerobot: also write the demos as one LeRobot v3.0 dataset, <out>/lerobot/<suite> (the HDF5 "
                   "files stay: the resumable record, with depth and camera poses).")
@click.option("--noise", type=click.FloatRange(0.0, 1.0), default=0.0, show_default=True,
              help="Execute the expert's arm actions with N(0, NOISE) added and store what the expert meant in each "
                   "state as the label (DART: demos that show recoveries; executed_actions keeps what ran).")
@click.option("--perturb", "perturb", multiple=True, metavar="AXIS=LEVEL",
              help="Draw every demo's scene perturbed as evaluation perturbs a trial, with draws of its own "
                   "(repeatable; object_shift=small|medium|swap, robot_init=small|medium|large): demos whose layouts "
                   "a policy cannot memorise. One folder per set of perturbations.")
def demos(suite_name: str, tasks: tuple[str, ...], episodes: int, image_size: int | None, out: str,
          fmt: str, noise: float, perturb: tuple[str, ...]) -> None:
    """Record scripted-expert demonstrations (successes only, scenes apart from the frozen trials) in
    the robomimic/LIBERO HDF5 layout with depth and camera poses; resumes an interrupted file. On the
    official LIBERO suites the scenes are new init states drawn by the benchmark's own placement and the
    images are stored as openpi's client sees them (rotated 180 degrees). On the Meta-World suites the
    package's own scripted policies demonstrate, and a demo keeps the state and the corner2 view that
    LeRobot's Meta-World env gives a policy (use --image-size 480, that env's size, to train for it)."""
    from tqdm import tqdm

    from gdbench.demos.record import check_demo_perturbations, record_task_demos
    from gdbench.families import family_of, load_suite

    suite = load_suite(suite_name)
    specs = [suite.task(t) for t in dict.fromkeys(tasks)] if tasks else list(suite.tasks)
    for t in specs:
        check_demo_perturbations(t, perturb)  # before any env is built
    size = image_size or family_of(suite).robot.image_size or 96
    dataset = Path(out) / "lerobot" / suite.name
    if fmt == "lerobot":
        from gdbench.demos.lerobot import check_export_deps, check_new_dataset

        check_export_deps()
        check_new_dataset(dataset)  # before hours of recording, not after
    bar = tqdm(total=episodes * len(specs), unit="demo", dynamic_ncols=True, file=sys.stderr)
    paths = []
    for t in specs:
        paths.append(record_task_demos(t, episodes, Path(out), size=size, progress=bar.update, noise=noise,
                                       perturb=perturb))
        bar.write(f"{t.name}: {paths[-1]}")
    bar.close()
    if fmt == "lerobot":
        _export_lerobot(paths, dataset, "h264")


def _export_lerobot(paths: list[Path], dataset: Path, codec: str, image_size: int | None = None) -> None:
    from tqdm import tqdm

    from gdbench.demos.lerobot import demo_file_info, demo_files, export_lerobot

    files = demo_files(paths)
    bar = tqdm(total=sum(demo_file_info(f)["demos"] for f in files), unit="episode", dynamic_ncols=True,
               file=sys.stderr, desc="LeRobot export")
    export_lerobot(files, dataset, codec=codec, progress=bar.update, image_size=image_size)
    bar.close()
    click.echo(f"LeRobot dataset: {dataset} (LeRobotDataset(repo_id=..., root={str(dataset)!r}))")


@cli.command("export-lerobot")
@click.argument("demo_paths", metavar="DEMOS...", nargs=-1, required=True, type=click.Path(exists=True))
@click.option("--out", required=True, type=click.Path(), help="The dataset folder to create (it must not exist).")
@click.option("--codec", type=click.Choice(["h264", "av1"]), default="h264", show_default=True,
              help="Video codec: H.264 decodes everywhere; AV1 (libsvtav1) is LeRobot's default and needs an "
                   "AV1 decoder where the dataset is read.")
@click.option("--image-size", type=int, callback=positive,
              help="Resize the frames down to this size (area average; default: the demos' own). Recorded in "
                   "meta/gdbench.json; a checkpoint gdbench ablate --train trains on it is fed alike.")
def export_lerobot_cmd(demo_paths: tuple[str, ...], out: str, codec: str, image_size: int | None = None) -> None:
    """Convert `gdbench demos` HDF5 files (or folders of them) into one LeRobot v3.0 dataset with the
    features of LeRobot's own env for them: LIBERO demos as its LIBERO datasets hold them (the two cameras
    as mp4 videos rotated 180 degrees, 8-D state, 7-D actions), Meta-World demos as its Meta-World env
    gives them (corner2 mirrored, 4-D state and actions); the instruction is the task."""
    from gdbench.demos.lerobot import check_export_deps, check_new_dataset

    check_export_deps(codec)
    check_new_dataset(Path(out))
    _export_lerobot([Path(p) for p in demo_paths], Path(out), codec, image_size)


@cli.command()
@click.argument("demo_dir", type=click.Path(exists=True))
def sidecars(demo_dir: str) -> None:
    """Depth, optical-flow and pseudo scene-flow sidecars of every demo file under DEMO_DIR."""
    from tqdm import tqdm

    from gdbench.demos.sidecars import pending_sidecars, write_sidecars

    root = Path(demo_dir)
    files = [root] if root.is_file() else sorted(p for p in root.rglob("*.hdf5") if not p.name.endswith(".sidecars.hdf5"))
    if not files:
        raise click.BadParameter(f"no demo files (*.hdf5) under {demo_dir}; record some with `gdbench demos`")
    # the total counts only the demos still to do, so the rate and the ETA are those of this run
    bar = tqdm(total=sum(pending_sidecars(f) for f in files), unit="demo", dynamic_ncols=True, file=sys.stderr)
    for f in files:
        bar.write(f"{f.name}: {write_sidecars(f, progress=bar.update)}")
    bar.close()


# ---------------------------------------------------------------------------- train


def _train_variant(ctx: click.Context, param: click.Parameter, value: str) -> str:
    from gdbench.errors import require_extra

    require_extra("gdbench train", "torch", "safetensors")  # the first of train's steps to need it
    from gdbench.models.gaussiandream.train import VARIANTS

    if value not in VARIANTS:
        raise click.BadParameter(f"unknown variant {value!r}; valid: {', '.join(VARIANTS)} ("
                                 + "; ".join(f"{k}: {v.about}" for k, v in VARIANTS.items()) + ")")
    return value


def check_device(device: str) -> str:
    """``device`` (cpu, cuda, cuda:N, mps) if torch can use it here, else a usage error naming the
    devices that are available (exit 2)."""
    import torch

    available = ["cpu"]
    if torch.cuda.is_available():
        available += ["cuda", *(f"cuda:{i}" for i in range(torch.cuda.device_count()))]
    mps = getattr(torch.backends, "mps", None)
    if mps is not None and mps.is_available():
        available.append("mps")
    name = device.strip().lower()
    if name not in available:
        known = name in ("cpu", "cuda", "mps") or (name.startswith("cuda:") and name[5:].isdigit())
        what = "is not available here" if known else "is not a device (cpu, cuda, cuda:N, mps)"
        raise click.BadParameter(f"{device!r} {what}; available here: {', '.join(available)} (torch "
                                 f"{torch.__version__}, CUDA {'available' if torch.cuda.is_available() else 'not available'})",
                                 param_hint="--device")
    return name


def _code_commit() -> str | None:
    from gdbench.paths import REPO_DIR
    from gdbench.protocol.store import git_revision

    return git_revision(REPO_DIR)


def model_config(scale: str, sets: tuple[str, ...]) -> Any:
    """The preset's GDConfig with ``--set FIELD=VALUE`` overrides (usage errors name the field)."""
    from gdbench.errors import did_you_mean
    from gdbench.models.gaussiandream.config import GDConfig
    from gdbench.policies.registry import parse_policy_args

    fields = {f.name for f in dataclasses.fields(GDConfig)} - {"extra", "use_prefix", "use_images"}  # the variant's
    bad = [a for a in sets if "=" not in a]
    if bad:
        raise click.BadParameter(f"{bad[0]!r}: expected FIELD=VALUE", param_hint="--set")
    overrides = parse_policy_args(sets)
    for k in overrides:
        if k not in fields:
            raise click.BadParameter(f"unknown model field {k!r}{did_you_mean(k, sorted(fields))}; valid: "
                                     f"{', '.join(sorted(fields))}", param_hint="--set")
    try:
        return GDConfig.from_dict({**GDConfig.preset(scale).to_dict(), **overrides})
    except (TypeError, ValueError) as e:
        raise click.BadParameter(str(e), param_hint="--set") from None


@cli.command()
@click.option("--data", "data_dir", required=True, type=click.Path(exists=True),
              help="Demos folder (gdbench demos, with gdbench sidecars unless --variant base).")
@click.option("--variant", default="full", show_default=True, callback=_train_variant,
              help="full | A | B | C | D (the paper's ablation rows) | base (no Z, no Gaussian objective) | z (Z, "
                   "action loss only) | blind (state + instruction only).")
@click.option("--steps", type=int, default=3000, show_default=True, callback=positive,
              help="Action-loss steps (every variant the same; Stage I's steps come on top).")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Checkpoint folder.")
@click.option("--scale", type=click.Choice(["small", "paper"]), default="small", show_default=True,
              help="Model sizes: small (a CPU) or the paper's.")
@click.option("--resume", is_flag=True, help="Continue the checkpoint in --out exactly where it stopped.")
@click.option("--batch", type=int, default=32, show_default=True, callback=positive)  # TrainConfig's defaults
@click.option("--lr", type=float, default=1e-3, show_default=True, help="Peak learning rate (AdamW).")
@click.option("--stage1-fraction", type=click.FloatRange(0.0, 1.0, max_open=True), default=0.25, show_default=True,
              help="Stage I (Gaussian objective only, horizons growing 1..5) runs int(steps x this) steps before "
                   "the action steps.")
@click.option("--warmup", type=int, default=100, show_default=True, callback=positive,
              help="Linear warmup steps of the learning rate (in each stage).")
@click.option("--frame-stride", type=int, default=1, show_default=True, callback=positive,
              help="Train on every K-th step of each demo (history and action chunks from the full-rate demo).")
@click.option("--pool", type=click.Choice(["avg", "spatial_softmax"]),
              help="Visual tokens: avg (G x G average pooling, the preset's) or spatial_softmax (G*G keypoints); "
                   "the token count is --set grid=N squared.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--task", "tasks", multiple=True, help="Only these tasks' demo files (repeatable).")
@click.option("--max-demos", type=int, callback=positive, help="At most this many demos per task.")
@click.option("--threads", type=int, default=1, show_default=True, callback=positive, help="torch CPU threads.")
@click.option("--device", default="cpu", show_default=True, help="cpu, cuda, cuda:N or mps (where torch sees one).")
@click.option("--checkpoint-every", type=int, default=200, show_default=True, callback=positive)
@click.option("--set", "model_sets", multiple=True, metavar="FIELD=VALUE",
              help="Override a model size of the preset (JSON value), e.g. --set grid=8 --set layers=4.")
def train(data_dir: str, variant: str, steps: int, out: str, scale: str, resume: bool, batch: int, lr: float,
          stage1_fraction: float, warmup: int, frame_stride: int, pool: str | None, seed: int, tasks: tuple[str, ...],
          max_demos: int | None, threads: int, device: str, checkpoint_every: int, model_sets: tuple[str, ...]) -> None:
    """Train the native GaussianDream policy (Stage I: Gaussian objective; Stage II: actions + lambda GD).
    With --resume the checkpoint's own configuration is used (the options of the run are ignored)."""
    from gdbench.errors import require_extra

    require_extra("gdbench train", "torch", "safetensors")
    import torch
    from tqdm import tqdm

    from gdbench.models.gaussiandream.train import TrainConfig, read_meta
    from gdbench.models.gaussiandream.train import train as run_training

    model_cfg = model_config(scale, model_sets)
    if pool:
        model_cfg = dataclasses.replace(model_cfg, pool=pool)
    device = check_device(device)
    torch.set_num_threads(threads)
    cfg = TrainConfig(variant=variant, steps=steps, batch=batch, lr=lr, seed=seed, stage1_fraction=stage1_fraction,
                      render_batch=min(TrainConfig.render_batch, batch), warmup=warmup, frame_stride=frame_stride)
    start, total = 0, cfg.total_steps
    if resume:
        meta = read_meta(Path(out))
        start, total = int(meta["step"]), TrainConfig.from_dict(meta["train"]).total_steps
    bar = tqdm(total=total, initial=start, unit="step", dynamic_ncols=True, file=sys.stderr)
    stamps: list[float] = []  # after each step (the data loading before the first is not training)

    def progress(logs: dict[str, float]) -> None:
        stamps.append(time.perf_counter())
        bar.update(1)
        keys = ("stage", "loss", "action", "render", "depth", "flow", "render_future", "depth_future")
        bar.set_postfix({k: (int(logs[k]) if k == "stage" else f"{logs[k]:.3f}") for k in keys if k in logs})

    tr = run_training(Path(data_dir), Path(out), model_cfg, cfg, resume=resume,
                      checkpoint_every=checkpoint_every, tasks=tasks, max_demos=max_demos, progress=progress,
                      device=device, code_commit=_code_commit())
    bar.close()
    rate = ""
    if len(stamps) > 1:
        dt = (stamps[-1] - stamps[0]) / (len(stamps) - 1)
        rate = f"; {dt:.2f} s per step, {tr.cfg.batch / dt:.1f} samples/s"
    rec = tr.record()
    click.echo(f"{out}: variant {tr.cfg.variant}, step {tr.step} ({rec['stage1_steps']} Stage I + "
               f"{rec['action_steps']} action steps), {len(tr.data)} samples from {len(tr.data.demos)} demos{rate}; "
               f"data loaded in {tr.data_load_s:.1f} s")


def train_ablation_variant(spec: str, v: Any, data_dir: Path, root: Path, steps: int, threads: int,
                           model_cfg: Any, device: str = "cpu", seed: int | None = None,
                           train_overrides: dict[str, Any] | None = None) -> Any:
    """Train (or resume, or reuse a finished) checkpoint of one ablation variant; the variant then
    runs that checkpoint through the gaussiandream-native card (through the lerobot card for a
    ``train = "lerobot:<recipe>"`` variant, trained by lerobot-train: :func:`_train_lerobot_variant`).

    The training variant is the ablation variant's ``train`` field when it has one (base, z, A-D,
    full, blind, lerobot:act, lerobot:diffusion), else the one its ``on`` switches name (none:
    ``base``, the policy without Z).
    ``seed`` (default the variant's): passed explicitly, the checkpoint is
    ``<root>/checkpoints/<spec>/<variant>/seed-<seed>`` (one per training seed), else
    ``<root>/checkpoints/<spec>/<variant>``. ``steps`` are action-loss steps, equal for every
    variant. ``device``: checked by :func:`check_device`. ``train_overrides``: other
    :class:`~gdbench.models.gaussiandream.train.TrainConfig` fields for every variant alike (the
    recipe: ``frame_stride``, ``batch``, ``lr``, ``warmup``, ...; a LeRobot variant reads ``batch``
    alone); a checkpoint trained with another configuration is refused rather than resumed or reused."""
    from gdbench.errors import require_extra
    from gdbench.policies.lerobot_train import recipe_of

    require_extra("gdbench ablate --train", "torch", "safetensors")
    device = check_device(device)
    run_seed = int(seed if seed is not None else v.seed)
    ckpt = root / "checkpoints" / spec / v.name
    if seed is not None:
        ckpt = ckpt / f"seed-{run_seed}"
    recipe = recipe_of(v.train)
    if recipe is not None:
        batch = int((train_overrides or {}).get("batch") or DEFAULT_BATCH)
        return _train_lerobot_variant(spec, v, recipe, data_dir, root, ckpt, steps, batch, run_seed, threads, device)
    import torch
    from tqdm import tqdm

    from gdbench.models.gaussiandream.train import VARIANTS
    from gdbench.models.gaussiandream.train import train as run_training

    torch.set_num_threads(threads)
    name, cfg = _variant_train_config(spec, v, steps, run_seed, dict(train_overrides or {}))
    done = _steps_done(ckpt, cfg, v.name)
    if done < cfg.total_steps:
        what = VARIANTS[name].about if name in VARIANTS else ", ".join(v.on)
        click.echo(f"== {spec}: training variant {v.name} ({name}: {what}; seed {run_seed}, {steps} action steps"
                   f"{f' + {cfg.stage1_steps} Stage I' if cfg.stage1_steps else ''}, {device}) -> {ckpt}")
        bar = tqdm(total=cfg.total_steps, initial=done, unit="step", dynamic_ncols=True, file=sys.stderr)
        run_training(data_dir, ckpt, model_cfg, cfg, resume=done > 0, progress=lambda logs: bar.update(1),
                     device=device, code_commit=_code_commit())
        bar.close()
    return dataclasses.replace(v, policy="gaussiandream-native", args={"checkpoint": str(ckpt)})


def _train_lerobot_variant(spec: str, v: Any, recipe: str, data_dir: Path, root: Path, ckpt: Path, steps: int,
                           batch: int, seed: int, threads: int, device: str) -> Any:
    """A LeRobot baseline (``train = "lerobot:<recipe>"``): the demos exported once to a LeRobot dataset
    (``<root>/datasets/<spec>/<digest of the demo files>``), ``lerobot-train`` on it for ``steps`` at
    ``batch`` (the native variants' budget), then the variant runs the checkpoint through the lerobot card."""
    from gdbench.policies.lerobot_train import IMAGE_SIZE, LeRobotTraining, steps_done, train_lerobot

    dataset, data = _lerobot_dataset(spec, data_dir, root, IMAGE_SIZE.get(recipe))
    training = LeRobotTraining(recipe, steps=steps, batch=batch, seed=seed, device=device, threads=threads)
    if steps_done(ckpt) < steps:
        click.echo(f"== {spec}: training variant {v.name} (LeRobot {recipe} by lerobot-train; seed {seed}, {steps} "
                   f"steps x batch {batch}, {device}) -> {ckpt}")
    folder = train_lerobot(training, dataset, ckpt.resolve(), data, code_commit=_code_commit(), echo=click.echo)
    return dataclasses.replace(v, policy="lerobot", args={**v.args, "path": str(folder)})


def _lerobot_dataset(spec: str, data_dir: Path, root: Path, size: int | None = None
                     ) -> tuple[Path, list[dict[str, Any]]]:
    """The LeRobot export of the demo files under ``data_dir`` (made once, reused while they are the same
    files; with ``size``, its frames resized down to it) and the files' records (hash, demos, who recorded
    them) for the provenance."""
    import hashlib
    import shutil

    from gdbench.demos.lerobot import demo_file_info, demo_files, export_lerobot
    from gdbench.models.gaussiandream.provenance import demo_file_record

    files = demo_files([data_dir])  # none: export_lerobot's own error names the folder
    data = [demo_file_record(f, int(demo_file_info(f)["demos"]), with_sidecars=False) for f in files]
    digest = hashlib.sha256("\n".join(d["sha256"] for d in data).encode()).hexdigest()[:12]
    dataset = (root / "datasets" / spec / (digest + (f"-{size}px" if size else ""))).resolve()
    if not dataset.is_dir():
        part = dataset.with_name(dataset.name + ".part")
        if part.exists():
            shutil.rmtree(part)  # an export cut short
        part.parent.mkdir(parents=True, exist_ok=True)
        click.echo(f"== {spec}: exporting {len(files)} demo file(s) to a LeRobot dataset -> {dataset}")
        export_lerobot(files, part, image_size=size)
        part.rename(dataset)
    return dataset, data


def _variant_train_config(spec: str, v: Any, steps: int, seed: int, overrides: dict[str, Any]) -> tuple[str, Any]:
    """The training variant of an ablation variant (its ``train``, else its switches) and its TrainConfig."""
    from gdbench.errors import GdbenchError
    from gdbench.models.gaussiandream.train import VARIANTS, TrainConfig, switches_for, variant_for

    fixed = {"variant", "steps", "seed", "switches"}
    known = {f.name for f in dataclasses.fields(TrainConfig)} - fixed
    bad = sorted(set(overrides) - known)
    if bad:
        raise GdbenchError(f"train_overrides {bad} are not TrainConfig fields one may set per grid; valid: "
                           f"{', '.join(sorted(known))}")
    name = str(v.train or "")
    if name:
        if name not in VARIANTS:
            raise GdbenchError(f"ablation {spec!r}, variant {v.name!r}: train = {name!r} is not a training variant; "
                               f"valid: {', '.join(VARIANTS)}")
        return name, TrainConfig(variant=name, steps=steps, seed=seed, **overrides)
    name = variant_for(tuple(v.on))
    return name, TrainConfig(variant=name, steps=steps, seed=seed,
                             switches=switches_for(v.on) if name == "custom" else None, **overrides)


def _steps_done(ckpt: Path, cfg: Any, variant: str) -> int:
    """The steps a checkpoint folder has trained (0 if none); one trained otherwise is refused, naming how."""
    from gdbench.errors import GdbenchError
    from gdbench.models.gaussiandream.train import TrainConfig, read_meta

    if not (ckpt / "checkpoint.json").is_file():
        return 0
    meta = read_meta(ckpt)
    if int(meta["train"]["steps"]) != cfg.steps:
        raise GdbenchError(f"{ckpt} was trained for {meta['train']['steps']} steps, not {cfg.steps}; pass "
                           f"--steps {meta['train']['steps']} or delete it")
    if str(meta["train"]["variant"]) != cfg.variant:
        raise GdbenchError(f"{ckpt} holds variant {meta['train']['variant']!r}, this ablation trains "
                           f"{cfg.variant!r} for {variant!r}; delete it or choose another --out")
    had = TrainConfig.from_dict(meta["train"]).to_dict()
    differ = {k: (had[k], val) for k, val in cfg.to_dict().items() if had.get(k) != val}
    if differ:
        raise GdbenchError(f"{ckpt} was trained with " + ", ".join(f"{k}={a!r}" for k, (a, _) in differ.items())
                           + ", this ablation asks for " + ", ".join(f"{k}={b!r}" for k, (_, b) in differ.items())
                           + "; delete it or choose another --out")
    return int(meta["step"])


# ---------------------------------------------------------------------------- serve
