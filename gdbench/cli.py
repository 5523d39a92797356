"""The ``gdbench`` command: run, serve, report, ablate, replay, demos, sidecars, train, list, plan, doctor.

User mistakes (unknown names, bad values, malformed files, unwritable folders) print one
paragraph naming the problem and the valid choices and exit with code 2, never a traceback.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import click

from gdbench.paths import results_dir
from gdbench.protocol.config import RECORD_MODES, VIDEO_MODES

EXIT_USAGE = 2


class _Group(click.Group):
    def invoke(self, ctx: click.Context):
        from gdbench.errors import GdbenchError

        try:
            return super().invoke(ctx)
        except GdbenchError as e:  # the one root: a message naming the problem, never a traceback
            click.echo(f"gdbench: error: {e}", err=True)
            ctx.exit(e.exit_code)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--suites-dir", type=click.Path(file_okay=False), envvar="GDBENCH_SUITES_DIR",
              help="Folder of suite files (default: the checkout's suites/).")
@click.option("--policies-dir", type=click.Path(file_okay=False), envvar="GDBENCH_POLICIES_DIR",
              help="Folder of policy cards (default: the checkout's policies/).")
def cli(suites_dir: str | None, policies_dir: str | None) -> None:
    """gdbench: seeded, resumable evaluation of manipulation policies on LIBERO-style and Meta-World suites."""
    for option, value, env in (("--suites-dir", suites_dir, "GDBENCH_SUITES_DIR"),
                               ("--policies-dir", policies_dir, "GDBENCH_POLICIES_DIR")):
        if value:
            if not Path(value).is_dir():
                raise click.BadParameter(f"{value!r} is not a folder", param_hint=option)
            os.environ[env] = value


# ---------------------------------------------------------------------------- run


def _positive(ctx: click.Context, param: click.Parameter, value: int | None) -> int | None:
    if value is not None and value <= 0:
        raise click.BadParameter(f"must be a positive integer, got {value}")
    return value


@cli.command()
@click.option("--suite", "suite_name", help="Suite to evaluate (see `gdbench list suites`).")
@click.option("--task", "tasks", multiple=True, help="Only these tasks (repeatable; default: all).")
@click.option("--trials", type=int, callback=_positive, help="Trials per task (default: the suite's, 50).")
@click.option("--policy", "policy_name", default="scripted", show_default=True,
              help="Policy card name or path to a card .toml (see `gdbench list policies`).")
@click.option("--policy-arg", "policy_args", multiple=True, metavar="KEY=VALUE", help="Override a card parameter.")
@click.option("--policy-seed", type=int, default=0, show_default=True, help="Seed for stochastic policies.")
@click.option("--workers", type=int, callback=_positive, help="Worker processes (default: all cores).")
@click.option("--out", type=click.Path(file_okay=False), help="Results root (default: results/).")
@click.option("--batch", type=int, callback=_positive, help="Episodes of a task each worker runs at once, their "
              "policy queries answered in one batched call (policies with act_batch; default 1).")
@click.option("--save-actions/--no-save-actions", default=True, show_default=True,
              help="Keep each episode's actions in the run (actions/), for the replay policy.")
@click.option("--video", type=click.Choice(VIDEO_MODES), help="Write mp4s of the agent and wrist views with the "
              "instruction and outcome to videos/<suite>/<task>/ (default: none; a resumed run keeps its own).")
@click.option("--video-max", type=int, callback=_positive, help="At most this many videos per task, the lowest "
              "trials (default 5).")
@click.option("--record", "record_mode", type=click.Choice(RECORD_MODES), help="'rerun': one .rrd per episode in "
              "recordings/<suite>/<task>/ (cameras, eef path, actions, chunks, subgoals, outcome; default: none).")
@click.option("--resume", "resume", help="Resume a run (its directory or run id under --out/runs/); episodes "
              "that ended with an error are run again.")
@click.option("--run-id", hidden=True, help="Name of the new run (default: <time>-<suite>-<policy>-<random>).")
@click.option("--label", hidden=True, help="Policy name in tables (default: the card's name).")
def run(suite_name: str | None, tasks: tuple[str, ...], trials: int | None, policy_name: str,
        policy_args: tuple[str, ...], policy_seed: int, workers: int | None, out: str | None,
        batch: int | None, save_actions: bool, video: str | None, video_max: int | None,
        record_mode: str | None, resume: str | None, run_id: str | None = None,
        label: str | None = None) -> None:
    """Evaluate a policy on a suite: every task x trial, results appended as they finish.

    Recording (``--video``, ``--record``) renders extra views but never changes an outcome. The
    same run from Python: :func:`gdbench.evaluate`.
    """
    from tqdm import tqdm

    from gdbench.api import prepare_run
    from gdbench.errors import SettingError
    from gdbench.policies.registry import parse_policy_args
    from gdbench.report.aggregate import aggregate
    from gdbench.report.load import load_episodes
    from gdbench.report.pipeline import suite_summary

    if resume:
        given = [name for name, value in (("--suite", suite_name), ("--task", tasks), ("--trials", trials),
                                          ("--policy-arg", policy_args), ("--batch", batch)) if value]
        if given:
            raise click.UsageError(f"--resume continues a run with its own settings; drop {', '.join(given)}")
    elif not suite_name:
        raise click.UsageError("--suite is required (or --resume RUN); see `gdbench list suites`")
    try:
        prepared = prepare_run(suite_name, policy_name, tasks=tasks, trials=trials,
                               policy_args=parse_policy_args(policy_args), policy_seed=policy_seed, workers=workers,
                               out=out, batch=batch, save_actions=save_actions, video=video, video_max=video_max,
                               record=record_mode, resume=resume, run_id=run_id, label=label)
    except SettingError as e:  # name the option it came from
        raise click.BadParameter(str(e), param_hint=f"--{e.setting.replace('_', '-')}") from None
    store, cfg, rec = prepared.store, prepared.config, prepared.config.recording
    if prepared.resumed:
        click.echo(f"resuming {store.run_dir} ({prepared.done} episodes already done"
                   + (f", {prepared.retried} that ended with an error run again)" if prepared.retried else ")"))
    click.echo(f"run {store.run_id}: {cfg.suite}, {len(cfg.tasks)} tasks x {cfg.trials} trials, policy "
               f"{prepared.policy_name} (convention {cfg.observation['convention']['name']}), {prepared.workers} workers"
               + (f", batches of {cfg.batch}" if cfg.batch > 1 else "") + f" -> {store.run_dir}")
    if rec.video != "none" or rec.record != "none":
        click.echo("recording: " + ", ".join(
            ([f"videos ({rec.video}, at most {rec.video_max} per task)"] if rec.video != "none" else [])
            + (["rerun .rrd per episode"] if rec.record != "none" else [])))
    counts = {"success": 0, "errors": 0}
    t0 = time.time()
    bar = tqdm(total=len(prepared.jobs), unit="ep", dynamic_ncols=True, file=sys.stderr)

    def progress(result: Any) -> None:
        counts["success"] += result.success
        counts["errors"] += result.error is not None
        bar.update(1)
        bar.set_postfix(success=f"{counts['success']}/{bar.n}", errors=counts["errors"])

    try:
        prepared.execute(progress)
    except KeyboardInterrupt:
        bar.close()
        click.echo(f"\ninterrupted; every finished episode is saved. Resume with: gdbench run --resume {store.run_dir}",
                   err=True)
        sys.exit(130)
    bar.close()
    click.echo(f"done in {time.time() - t0:.1f} s")
    agg = aggregate(load_episodes([store.run_dir]))
    click.echo(suite_summary(agg))
    if counts["errors"]:
        click.echo(f"{counts['errors']} episode(s) ended with an error; see 'error' in {store.episodes_path}. Run "
                   f"them again with: gdbench run --resume {store.run_dir}", err=True)


# ---------------------------------------------------------------------------- ablate


@cli.command()
@click.option("--spec", "spec_name", required=True, help="Ablation spec: a name in ablations/ or a .toml path.")
@click.option("--suite", "suites", multiple=True, help="Only these of the spec's suites (repeatable).")
@click.option("--task", "tasks", multiple=True, help="Only these tasks (repeatable; default: the spec's, else all).")
@click.option("--trials", type=int, callback=_positive, help="Trials per task (default: the spec's, else the suite's).")
@click.option("--workers", type=int, callback=_positive, help="Worker processes (default: all cores).")
@click.option("--out", type=click.Path(file_okay=False), help="Results root (default: results/).")
@click.option("--report-only", is_flag=True, help="Only build the grid from the runs that exist.")
@click.option("--train", "train_variants", is_flag=True,
              help="Train every variant natively first (gdbench train on --data, the same seed and steps; the "
                   "variant's switches pick the objective), then evaluate its checkpoint in-process.")
@click.option("--data", "data_dir", type=click.Path(exists=True), help="With --train: the demos folder.")
@click.option("--steps", type=int, default=3000, show_default=True, callback=_positive,
              help="With --train: optimiser steps per variant.")
@click.option("--threads", type=int, default=1, show_default=True, callback=_positive,
              help="With --train: torch CPU threads.")
@click.option("--set", "model_sets", multiple=True, metavar="FIELD=VALUE",
              help="With --train: override a model size of the small preset (JSON value).")
@click.pass_context
def ablate(ctx: click.Context, spec_name: str, suites: tuple[str, ...], tasks: tuple[str, ...], trials: int | None,
           workers: int | None, out: str | None, report_only: bool, train_variants: bool, data_dir: str | None,
           steps: int, threads: int, model_sets: tuple[str, ...]) -> None:
    """Run (or resume) every variant of an ablation spec and print the grid as the paper does."""
    from gdbench.errors import GdbenchError
    from gdbench.paths import ablations_dir, reference_dir
    from gdbench.protocol.store import RunStore
    from gdbench.report.ablation import load_spec
    from gdbench.report.pipeline import ablation_report

    path = Path(spec_name)
    if path.suffix != ".toml":
        path = ablations_dir() / f"{spec_name}.toml"
        if not path.is_file():
            from gdbench.errors import UnknownNameError

            raise UnknownNameError("ablation spec", spec_name, [p.stem for p in ablations_dir().glob("*.toml")])
    spec = load_spec(path)
    bad = [s for s in suites if s not in spec.suites]
    if bad:
        raise click.BadParameter(f"{bad} not in the spec's suites ({', '.join(spec.suites)})", param_hint="--suite")
    spec = dataclasses.replace(spec, suites=tuple(suites) or spec.suites, tasks=tuple(tasks) or spec.tasks,
                               trials=trials or spec.trials)
    root = Path(out) if out else results_dir()
    if train_variants and not report_only:
        if not data_dir:
            raise click.BadParameter("--train needs --data DIR (demos from gdbench demos + gdbench sidecars)",
                                     param_hint="--data")
        model_cfg = _model_config("small", model_sets)
        spec = dataclasses.replace(spec, variants=tuple(
            _train_ablation_variant(spec.name, v, Path(data_dir), root, steps, threads, model_cfg)
            for v in spec.variants))
    run_dirs = []
    for v in spec.variants:
        for suite in spec.suites:
            rdir = root / "runs" / spec.run_id(v.name, suite)
            if report_only:
                if (rdir / "run.json").is_file():
                    run_dirs.append(rdir)
                continue
            click.echo(f"== {spec.name}: variant {v.name} on {suite}")
            if (rdir / "run.json").is_file():
                cfg = RunStore.open(rdir).run_config
                want_tasks = tuple(spec.tasks) if spec.tasks else None
                if (spec.trials and cfg.trials != spec.trials) or (want_tasks and cfg.tasks != want_tasks):
                    raise GdbenchError(f"{rdir} exists with trials={cfg.trials}, tasks={list(cfg.tasks)}; this "
                                       f"ablation asks for other ones. Delete that run or choose another --out")
                ctx.invoke(run, resume=str(rdir), out=str(root), workers=workers)
            else:
                ctx.invoke(run, suite_name=suite, tasks=spec.tasks, trials=spec.trials, policy_name=v.policy,
                           policy_args=tuple(f"{k}={json.dumps(val)}" for k, val in v.args.items()),
                           policy_seed=v.seed, workers=workers, out=str(root), run_id=rdir.name,
                           label=spec.label(v.name))
            run_dirs.append(rdir)
    if not run_dirs:
        raise GdbenchError(f"no runs of ablation {spec.name!r} under {root / 'runs'}; run `gdbench ablate --spec "
                           f"{spec_name}` first")
    click.echo(ablation_report(spec, run_dirs, root / "ablations" / spec.name, reference_dir()).output, nl=False)


def _train_ablation_variant(spec: str, v: Any, data_dir: Path, root: Path, steps: int, threads: int,
                            model_cfg: Any) -> Any:
    """Train (or resume, or reuse a finished) checkpoint of one ablation variant; the variant then
    runs that checkpoint through the gaussiandream-native card."""
    import torch
    from tqdm import tqdm

    from gdbench.errors import GdbenchError
    from gdbench.models.gaussiandream.train import TrainConfig, read_meta, switches_for
    from gdbench.models.gaussiandream.train import train as run_training

    torch.set_num_threads(threads)
    ckpt = root / "checkpoints" / spec / v.name
    cfg = TrainConfig(variant="full", steps=steps, seed=v.seed, switches=switches_for(v.on))
    done = 0
    if (ckpt / "checkpoint.json").is_file():
        meta = read_meta(ckpt)
        if int(meta["train"]["steps"]) != steps:
            raise GdbenchError(f"{ckpt} was trained for {meta['train']['steps']} steps, not {steps}; pass "
                               f"--steps {meta['train']['steps']} or delete it")
        done = int(meta["step"])
    if done < steps:
        click.echo(f"== {spec}: training variant {v.name} ({', '.join(v.on) or 'no Gaussian objective'}) "
                   f"-> {ckpt}")
        bar = tqdm(total=steps, initial=done, unit="step", dynamic_ncols=True, file=sys.stderr)
        run_training(data_dir, ckpt, model_cfg, cfg, resume=done > 0,
                     progress=lambda logs: bar.update(1))
        bar.close()
    return dataclasses.replace(v, policy="gaussiandream-native", args={"checkpoint": str(ckpt)})


# ---------------------------------------------------------------------------- replay


@cli.command()
@click.argument("run_ref", metavar="RUN")
@click.option("--task", "task_name", required=True, help="Task of the episode (one of the run's tasks).")
@click.option("--trial", type=click.IntRange(min=0), required=True, help="Trial index of the episode.")
@click.option("--out", type=click.Path(dir_okay=False), help="Where to write the .rrd (default: "
              "RUN/recordings/<suite>/<task>/<trial>.rrd).")
@click.option("--open", "open_viewer", is_flag=True, help="Also open the recording in the rerun viewer (needs a "
              "display; headless, the file is only written).")
def replay(run_ref: str, task_name: str, trial: int, out: str | None, open_viewer: bool) -> None:
    """Re-run a stored episode from its recorded actions and write its rerun recording (.rrd).

    RUN is a run directory or a run id under results/runs/. The replay must end exactly as the
    stored episode did; if it does not, that is reported and the exit code is 1.
    """
    import shutil
    import subprocess

    from gdbench.api import check_rerun
    from gdbench.protocol.replay import replay_episode

    check_rerun()
    rdir = Path(run_ref)
    if not (rdir / "run.json").is_file() and (results_dir() / "runs" / run_ref / "run.json").is_file():
        rdir = results_dir() / "runs" / run_ref
    rep = replay_episode(rdir, task_name, trial, out)
    r = rep.result
    outcome = f"error {r.error.type}: {r.error.message}" if r.error else ("success" if r.success else "failure")
    click.echo(f"replayed {r.suite}/{r.task} trial {r.trial}: {outcome} after {r.steps} steps")
    for p in rep.written:
        click.echo(f"wrote {p}")
    if not any(p.suffix == ".rrd" for p in rep.written):
        click.echo("the recording could not be written (see the warning above)", err=True)
        sys.exit(1)
    if rep.stored is None:
        click.echo("note: the run has no stored record of this episode to compare with", err=True)
    elif not rep.reproduced:
        s = rep.stored
        click.echo(f"warning: the replay differs from the stored episode (stored: success={s.success}, steps={s.steps},"
                   f" final state {s.final_state_hash[:12]}; replay: success={r.success}, steps={r.steps}, final "
                   f"state {r.final_state_hash[:12]})", err=True)
        sys.exit(1)
    else:
        click.echo("identical to the stored episode (success, steps, final state hash)")
    if open_viewer:
        rrd = next(p for p in rep.written if p.suffix == ".rrd")
        viewer = shutil.which("rerun")
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or viewer is None:
            click.echo(f"no display or rerun viewer here; open it elsewhere with: rerun {rrd}", err=True)
        else:
            subprocess.Popen([viewer, str(rrd)], start_new_session=True)


# ---------------------------------------------------------------------------- demos


@cli.command()
@click.option("--suite", "suite_name", required=True, help="Suite whose tasks to demonstrate.")
@click.option("--task", "tasks", multiple=True, help="Only these tasks (repeatable; default: all).")
@click.option("--episodes", type=int, default=50, show_default=True, callback=_positive,
              help="Successful demos per task.")
@click.option("--image-size", type=int, default=96, show_default=True, callback=_positive,
              help="Render size (the small native model's input size, 96; it must match the model's).")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Folder for <suite>/<task>.hdf5.")
def demos(suite_name: str, tasks: tuple[str, ...], episodes: int, image_size: int, out: str) -> None:
    """Record scripted-expert demonstrations (successes only, scenes apart from the frozen trials) in
    the robomimic/LIBERO HDF5 layout with depth and camera poses; resumes an interrupted file."""
    from tqdm import tqdm

    from gdbench.demos.record import record_task_demos
    from gdbench.families import load_suite

    suite = load_suite(suite_name)
    specs = [suite.task(t) for t in dict.fromkeys(tasks)] if tasks else list(suite.tasks)
    bar = tqdm(total=episodes * len(specs), unit="demo", dynamic_ncols=True, file=sys.stderr)
    for t in specs:
        path = record_task_demos(t, episodes, Path(out), size=image_size, progress=bar.update)
        bar.write(f"{t.name}: {path}")
    bar.close()


@cli.command()
@click.argument("demo_dir", type=click.Path(exists=True))
def sidecars(demo_dir: str) -> None:
    """Depth, optical-flow and pseudo scene-flow sidecars of every demo file under DEMO_DIR."""
    from tqdm import tqdm

    from gdbench.demos.sidecars import write_sidecars

    root = Path(demo_dir)
    files = [root] if root.is_file() else sorted(p for p in root.rglob("*.hdf5") if not p.name.endswith(".sidecars.hdf5"))
    if not files:
        raise click.BadParameter(f"no demo files (*.hdf5) under {demo_dir}; record some with `gdbench demos`")
    bar = tqdm(unit="demo", dynamic_ncols=True, file=sys.stderr)
    for f in files:
        bar.write(f"{f.name}: {write_sidecars(f, progress=bar.update)}")
    bar.close()


# ---------------------------------------------------------------------------- train


def _train_variant(ctx: click.Context, param: click.Parameter, value: str) -> str:
    from gdbench.models.gaussiandream.train import VARIANTS

    if value not in VARIANTS:
        raise click.BadParameter(f"unknown variant {value!r}; valid: {', '.join(VARIANTS)} (full: the whole "
                                 f"objective; A-D: the paper's ablation rows; base: the policy without Z)")
    return value


def _model_config(scale: str, sets: tuple[str, ...]) -> Any:
    """The preset's GDConfig with ``--set FIELD=VALUE`` overrides (usage errors name the field)."""
    from gdbench.errors import did_you_mean
    from gdbench.models.gaussiandream.config import GDConfig
    from gdbench.policies.registry import parse_policy_args

    fields = {f.name for f in dataclasses.fields(GDConfig)} - {"extra", "use_prefix"}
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
              help="full | A | B | C | D (the paper's ablation rows) | base (no Z, no Gaussian objective).")
@click.option("--steps", type=int, default=3000, show_default=True, callback=_positive, help="Optimiser steps.")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Checkpoint folder.")
@click.option("--scale", type=click.Choice(["small", "paper"]), default="small", show_default=True,
              help="Model sizes: small (a CPU) or the paper's.")
@click.option("--resume", is_flag=True, help="Continue the checkpoint in --out exactly where it stopped.")
@click.option("--batch", type=int, default=16, show_default=True, callback=_positive)
@click.option("--lr", type=float, default=3e-4, show_default=True, help="Peak learning rate (AdamW).")
@click.option("--stage1-fraction", type=click.FloatRange(0.0, 1.0, max_open=True), default=0.25, show_default=True,
              help="Share of the steps in Stage I (Gaussian objective only, horizons growing 1..5).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--task", "tasks", multiple=True, help="Only these tasks' demo files (repeatable).")
@click.option("--max-demos", type=int, callback=_positive, help="At most this many demos per task.")
@click.option("--threads", type=int, default=1, show_default=True, callback=_positive, help="torch CPU threads.")
@click.option("--device", default="cpu", show_default=True, help="cpu, or cuda / cuda:N when torch sees a GPU.")
@click.option("--checkpoint-every", type=int, default=200, show_default=True, callback=_positive)
@click.option("--set", "model_sets", multiple=True, metavar="FIELD=VALUE",
              help="Override a model size of the preset (JSON value), e.g. --set grid=8 --set layers=4.")
def train(data_dir: str, variant: str, steps: int, out: str, scale: str, resume: bool, batch: int, lr: float,
          stage1_fraction: float, seed: int, tasks: tuple[str, ...], max_demos: int | None, threads: int,
          device: str, checkpoint_every: int, model_sets: tuple[str, ...]) -> None:
    """Train the native GaussianDream policy (Stage I: Gaussian objective; Stage II: actions + lambda GD)."""
    import torch
    from tqdm import tqdm

    from gdbench.models.gaussiandream.train import TrainConfig, read_meta
    from gdbench.models.gaussiandream.train import train as run_training

    model_cfg = _model_config(scale, model_sets)
    if device != "cpu" and not (device.startswith("cuda") and torch.cuda.is_available()):
        raise click.BadParameter(f"{device!r} is not available here (torch {torch.__version__}, CUDA "
                                 f"{'available' if torch.cuda.is_available() else 'not available'}); use cpu",
                                 param_hint="--device")
    torch.set_num_threads(threads)
    cfg = TrainConfig(variant=variant, steps=steps, batch=batch, lr=lr, seed=seed, stage1_fraction=stage1_fraction,
                      render_batch=min(TrainConfig.render_batch, batch))
    start = int(read_meta(Path(out))["step"]) if resume else 0
    if resume:
        steps = int(read_meta(Path(out))["train"]["steps"])
    bar = tqdm(total=steps, initial=start, unit="step", dynamic_ncols=True, file=sys.stderr)
    stamps: list[float] = []  # after each step (the data loading before the first is not training)

    def progress(logs: dict[str, float]) -> None:
        stamps.append(time.perf_counter())
        bar.update(1)
        keys = ("stage", "loss", "action", "render", "depth", "flow", "render_future", "depth_future")
        bar.set_postfix({k: (int(logs[k]) if k == "stage" else f"{logs[k]:.3f}") for k in keys if k in logs})

    tr = run_training(Path(data_dir), Path(out), model_cfg, cfg, resume=resume,
                      checkpoint_every=checkpoint_every, tasks=tasks, max_demos=max_demos, progress=progress,
                      device=device)
    bar.close()
    rate = ""
    if len(stamps) > 1:
        dt = (stamps[-1] - stamps[0]) / (len(stamps) - 1)
        rate = f"; {dt:.2f} s per step, {tr.cfg.batch / dt:.1f} samples/s"
    click.echo(f"{out}: variant {tr.cfg.variant}, step {tr.step}, {len(tr.data)} samples from "
               f"{len(tr.data.demos)} demos{rate}")


# ---------------------------------------------------------------------------- serve


@cli.command()
@click.option("--policy", "policy_name", required=True, help="Policy card name, card .toml or module:factory.")
@click.option("--policy-arg", "policy_args", multiple=True, metavar="KEY=VALUE", help="Override a card parameter.")
@click.option("--policy-seed", type=int, default=0, show_default=True, help="Seed the policy is built with.")
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Address to bind (0.0.0.0 to accept other machines; then set an API key).")
@click.option("--port", type=click.IntRange(0, 65535), default=8000, show_default=True,
              help="Port (0 picks a free one and prints it).")
@click.option("--api-key", envvar="GDBENCH_API_KEY", default="", help="Require 'Authorization: Api-Key KEY' "
              "(default: $GDBENCH_API_KEY; none when unset).")
def serve(policy_name: str, policy_args: tuple[str, ...], policy_seed: int, host: str, port: int,
          api_key: str) -> None:
    """Serve a gdbench policy over the openpi / GaussianDream websocket protocol (and /healthz)."""
    import signal
    import threading

    from gdbench.errors import GdbenchError
    from gdbench.policies.registry import load_card, make_policy, parse_policy_args
    from gdbench.policies.server import PolicyServer

    card = load_card(policy_name).with_overrides(parse_policy_args(policy_args))
    try:
        server = PolicyServer(lambda: make_policy(card, seed=policy_seed), card.name, card.adapter, host, port,
                              api_key)
    except OSError as e:
        raise GdbenchError(f"cannot listen on {host}:{port}: {e.strerror or e}") from None
    conv = server.requirements.convention
    click.echo(f"serving policy {card.name} ({card.adapter}, convention {conv}) on ws://{server.host}:{server.port}"
               f" (health: http://{server.host}:{server.port}/healthz"
               + (", API key required)" if api_key else ")"), err=False)
    if host not in ("127.0.0.1", "localhost", "::1") and not api_key:
        click.echo(f"warning: listening on {host} without an API key: anyone who reaches it can query the policy",
                   err=True)
    sys.stdout.flush()
    signal.signal(signal.SIGTERM, lambda *_: threading.Thread(target=server.shutdown, daemon=True).start())
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        server.shutdown()
    click.echo(f"stopped after {server.requests} request(s)")


# ---------------------------------------------------------------------------- report


@cli.group()
def report() -> None:
    """Tables, plots and paired comparisons from stored runs."""


def _formats(ctx: click.Context, param: click.Parameter, value: str) -> tuple[str, ...]:
    from gdbench.report.render import FORMATS

    chosen = tuple(f.strip() for f in value.split(",") if f.strip())
    bad = [f for f in chosen if f not in FORMATS]
    if bad or not chosen:
        raise click.BadParameter(f"unknown format(s) {bad or value!r}; valid: {', '.join(FORMATS)} "
                                 f"(comma-separated)")
    return chosen


@report.command("tables")
@click.option("--runs", "runs", multiple=True, type=click.Path(), help="Run dirs or folders of runs "
              "(default: results/runs).")
@click.option("--out", type=click.Path(), help="Output folder (default: results/tables).")
@click.option("--format", "formats", default="csv,md,tex,html", show_default=True, callback=_formats,
              help="Formats of the paper-layout tables (comma-separated: csv, md, tex, html).")
@click.option("--ci", is_flag=True, help="Show the 95% Wilson interval in every measured cell.")
@click.option("--reference", default="paper", show_default=True,
              help="Published rows printed beside measured ones: 'paper' (results/reference/), 'none', or a folder "
                   "of reference CSVs.")
def report_tables(runs: tuple[str, ...], out: str | None, formats: tuple[str, ...], ci: bool,
                  reference: str) -> None:
    """Success tables: the LIBERO table (Spatial/Object/Goal/Long/Average) with the paper's reported
    rows, group tables for suites with report groups, per-task tables, and flat CSV/Markdown data."""
    from gdbench.paths import reference_dir
    from gdbench.report.pipeline import tables_report

    if reference == "none":
        ref_dir = None
    elif reference == "paper":
        ref_dir = reference_dir()
    else:
        ref_dir = Path(reference)
        if not ref_dir.is_dir():
            raise click.BadParameter(f"{reference!r} is not a folder (use 'paper', 'none' or a folder of CSVs)",
                                     param_hint="--reference")
    rep = tables_report([Path(r) for r in runs] or [results_dir() / "runs"],
                        Path(out) if out else results_dir() / "tables", formats, ci, ref_dir)
    click.echo(rep.output, nl=False)


@report.command("plots")
@click.option("--runs", "runs", multiple=True, type=click.Path(), help="Run dirs or folders of runs "
              "(default: results/runs).")
@click.option("--suite", "suites", multiple=True, help="Only these suites (default: every suite in the runs).")
@click.option("--out", type=click.Path(), help="Output folder (default: results/plots).")
def report_plots(runs: tuple[str, ...], suites: tuple[str, ...], out: str | None) -> None:
    """Per-task success bars with 95% interval whiskers, one colour per policy (PNG and PDF)."""
    from gdbench.report.pipeline import plots_report

    rep = plots_report([Path(r) for r in runs] or [results_dir() / "runs"],
                       Path(out) if out else results_dir() / "plots", list(suites))
    click.echo(rep.output, nl=False)


@report.command("all")
@click.option("--runs", "runs", multiple=True, type=click.Path(), help="Run dirs or folders of runs "
              "(default: results/runs).")
@click.option("--out", type=click.Path(file_okay=False), help="Results root to write tables/, plots/ and "
              "ablations/ into (default: results/).")
@click.option("--ci", is_flag=True, help="Show the 95% Wilson interval in every measured cell.")
@click.pass_context
def report_all(ctx: click.Context, runs: tuple[str, ...], out: str | None, ci: bool) -> None:
    """Everything at once: tables (with the paper's rows), plots, and the grid of every ablation in
    ablations/ whose runs exist under the results root."""
    from gdbench.paths import ablations_dir

    root = Path(out) if out else results_dir()
    run_args = runs or (str(root / "runs"),)
    from gdbench.report.render import FORMATS

    ctx.invoke(report_tables, runs=run_args, out=str(root / "tables"), ci=ci, formats=FORMATS)
    ctx.invoke(report_plots, runs=run_args, out=str(root / "plots"))
    for spec in sorted(ablations_dir().glob("*.toml")):
        from gdbench.report.ablation import load_spec

        s = load_spec(spec)
        if any((root / "runs" / s.run_id(v.name, suite)).is_dir() for v in s.variants for suite in s.suites):
            ctx.invoke(ablate, spec_name=str(spec), out=str(root), report_only=True)


@report.command("compare")
@click.argument("run_a", type=click.Path())
@click.argument("run_b", type=click.Path())
@click.option("--out", type=click.Path(), help="Also write compare.csv and compare.md into this folder.")
def report_compare(run_a: str, run_b: str, out: str | None) -> None:
    """Paired comparison of two runs on the same trials: B - A with a 95% interval and McNemar's test."""
    from gdbench.report.pipeline import compare_report

    rep = compare_report(run_a, run_b, results_dir() / "runs", Path(out) if out else None)
    click.echo(rep.output, nl=False)


# ---------------------------------------------------------------------------- list


@cli.group("list")
def list_() -> None:
    """What exists: suites, tasks, policies."""


@list_.command("suites")
def list_suites() -> None:
    from gdbench.families import available_suites, load_suite

    for name in available_suites():
        s = load_suite(name)
        click.echo(f"{name:18s} {len(s.tasks):3d} tasks  budget {s.max_steps:4d} steps  {s.description}")


@list_.command("tasks")
@click.option("--suite", "suite_name", required=True, help="Suite name.")
def list_tasks(suite_name: str) -> None:
    from gdbench.families import load_suite

    s = load_suite(suite_name)
    for t in s.tasks:
        click.echo(f"{t.name:24s} {t.instruction}")


@list_.command("policies")
def list_policies() -> None:
    from gdbench.policies.registry import available_policies, load_card

    for name in available_policies():
        c = load_card(name)
        click.echo(f"{name:21s} adapter={c.adapter:21s} {c.description}")


# ---------------------------------------------------------------------------- plan


@cli.command()
@click.option("--suite", "suites", multiple=True, help="Suite(s) (default: all).")
@click.option("--verify", "mode", flag_value="verify", default=True, help="Regenerate and compare (default).")
@click.option("--write", "mode", flag_value="write", help="Regenerate and overwrite the frozen init states.")
def plan(suites: tuple[str, ...], mode: str) -> None:
    """Frozen init states: verify (regenerate and compare) or write them."""
    from gdbench.families import available_suites, load_suite
    from gdbench.families.init_states import verify_suite_states, write_suite_states

    names = list(suites) or available_suites()
    bad = 0
    for name in names:
        s = load_suite(name)
        if mode == "write":
            path = write_suite_states(s, progress=lambda t, n=name: click.echo(f"  {n}/{t}"))
            click.echo(f"wrote {len(s.tasks)} x {s.trials} init states of {name}; manifest {path}")
            continue
        diffs = verify_suite_states(s, progress=lambda t: None)
        if diffs:
            bad += len(diffs)
            for d in diffs:
                where = f"{name}/{d.task}" + (f" trial {d.trial}" if d.trial is not None else "")
                click.echo(f"DIFFERENT {where}: {d.message}")
        else:
            click.echo(f"ok {name}: {len(s.tasks)} tasks x {s.trials} trials identical to the committed states")
    if bad:
        sys.exit(1)


# ---------------------------------------------------------------------------- doctor


@cli.command()
def doctor() -> None:
    """Report the GL backend, versions, and a test render."""
    from gdbench.sim.gl import select_backend

    choice = select_backend()
    click.echo(f"GL backend: {choice.backend} ({choice.reason})")
    from gdbench.protocol.store import collect_versions

    for k, v in collect_versions().items():
        click.echo(f"  {k:10s} {v}")
    import mujoco
    import numpy as np

    t0 = time.perf_counter()
    try:
        m = mujoco.MjModel.from_xml_string(
            '<mujoco><worldbody><light pos="0 0 2"/><geom type="box" size=".2 .2 .2" rgba="1 0 0 1"/>'
            '<camera name="c" pos="0 -1 0.3" xyaxes="1 0 0 0 0.3 1"/></worldbody></mujoco>')
        r = mujoco.Renderer(m, 64, 64)
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        r.update_scene(d, camera="c")
        img = r.render()
        r.close()
    except Exception as e:  # noqa: BLE001 - doctor reports, it does not crash
        click.echo(f"test render: FAILED ({type(e).__name__}: {e})")
        click.echo(f"hint: {choice.hint()}")
        sys.exit(1)
    red = float(np.mean(img[..., 0] > 128))
    click.echo(f"test render: ok, 64x64 in {1000 * (time.perf_counter() - t0):.0f} ms, red box covers {red:.0%}")
    click.echo(json.dumps({"backend": choice.backend, "render_ok": True}))


def main() -> None:
    import gdbench.sim  # noqa: F401 - select the GL backend before anything imports MuJoCo

    cli(prog_name="gdbench")


if __name__ == "__main__":
    main()
