"""``gdbench run``, ``gdbench ablate`` and ``gdbench replay``: evaluations and stored episodes."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

import click

from gdbench.cli.base import cli, positive
from gdbench.cli.training import DEFAULT_BATCH, model_config, train_ablation_variant
from gdbench.errors import GdbenchError, SettingError, count
from gdbench.paths import results_dir
from gdbench.protocol.request import RESUME_KEEPS, EvalRequest, cli_options, flag_of, resume_conflicts


@cli.command()
@cli_options
def run(**options: Any) -> None:
    """Evaluate a policy on a suite: every task x trial, results appended as they finish.

    Recording (``--video``, ``--record``) renders extra views but never changes an outcome. The
    same run from Python: :func:`gdbench.evaluate`; the options are the fields of
    :class:`gdbench.protocol.request.EvalRequest`.
    """
    from gdbench.api import prepare_run, until_decided

    if options.get("resume"):
        given = resume_conflicts(options)
        if given:
            raise click.UsageError(f"--resume continues a run with its own settings; drop "
                                   f"{', '.join(flag_of(g) for g in given)}")
    elif not options.get("suite"):
        raise click.UsageError("--suite is required (or --resume RUN); see `gdbench list suites`")
    if options.get("stopping") and not options.get("until_decided"):
        raise click.UsageError("--stopping sets the rule of --until-decided RUN_A; give that too")
    try:
        request = EvalRequest.from_cli(options)
        prepared = prepare_run(request)
        if request.until_decided:
            until_decided(prepared, request.until_decided, **request.stopping)
    except SettingError as e:  # name the option it came from
        raise click.BadParameter(str(e), param_hint=flag_of(e.setting)) from None
    _execute(prepared, request)


def _execute(prepared: Any, request: EvalRequest) -> None:
    """Run a prepared run with a progress bar, and print its outcome (exit 3 when episodes ended in errors)."""
    _announce(prepared, request)
    t0 = time.time()
    counts = _run_with_progress(prepared)
    click.echo(f"done in {time.time() - t0:.1f} s: {_counted(counts)}")
    _print_outcome(prepared, counts)


def _announce(prepared: Any, request: EvalRequest) -> None:
    """What is about to run: the run, its policy and workers, and any latency, perturbation, recording."""
    store, cfg, rec = prepared.store, prepared.config, prepared.config.recording
    if prepared.resumed:
        click.echo(f"resuming {store.run_dir} ({count(prepared.done, 'episode')} already done"
                   + (f", {prepared.retried} that ended with an error run again)" if prepared.retried else ")"))
    if cfg.shard:
        click.echo(f"shard {cfg.shard[0]}/{cfg.shard[1]}: {len(cfg.planned())} of the plan's "
                   f"{count(len(cfg.plan()), 'episode')}")
    click.echo(f"run {store.run_id}: {cfg.suite}, {count(len(cfg.tasks), 'task')} x {count(cfg.trials, 'trial')}, "
               f"policy {prepared.policy_name} (convention {prepared.convention}"
               + (f"; labelled {cfg.policy} in tables" if cfg.policy != prepared.policy_name else "")
               + f"), {count(prepared.workers, 'worker')}"
               + (f", batches of {cfg.batch}" if cfg.batch > 1 else "")
               + (f", on Ray ({request.ray_address or 'a local cluster'})" if request.executor == "ray" else "")
               + f" -> {store.run_dir}")
    if cfg.latency.active:
        click.echo(f"latency: {cfg.latency.model_text} per query, {cfg.latency.execution} execution (modelled time, "
                   f"the same on every machine)")
    if cfg.perturbations:
        click.echo(f"perturbed: {', '.join(cfg.perturbations)} (every trial, paired with its clean trial)")
    if rec.video != "none" or rec.record != "none":
        click.echo("recording: " + ", ".join(
            ([f"videos ({rec.video}, at most {rec.video_max} per task)"] if rec.video != "none" else [])
            + (["rerun .rrd per episode"] if rec.record != "none" else [])))


def _run_with_progress(prepared: Any) -> dict[str, int]:
    """Execute the run behind a progress bar; the outcome counts. An interrupt or SIGTERM stops it with every
    finished episode kept, the command to resume printed, and its own exit code."""
    from tqdm import tqdm

    store = prepared.store
    counts = {"success": 0, "failures": 0, "errors": 0}
    bar = tqdm(total=len(prepared.jobs), unit="ep", dynamic_ncols=True, file=sys.stderr)

    def progress(result: Any) -> None:
        kind = "errors" if result.error is not None else "success" if result.success else "failures"
        counts[kind] += 1
        bar.update(1)
        bar.set_postfix(success=f"{counts['success']}/{bar.n}", errors=counts["errors"])

    def terminated(signum: int, frame: Any) -> None:
        raise RunTerminated(signum)

    previous = signal.signal(signal.SIGTERM, terminated)
    try:
        prepared.execute(progress)
    except (KeyboardInterrupt, RunTerminated) as e:
        bar.close()
        how = "terminated (SIGTERM)" if isinstance(e, RunTerminated) else "interrupted"
        click.echo(f"\n{how}; every finished episode is saved ({_counted(counts)}). Resume with: "
                   f"gdbench run --resume {store.run_dir}", err=True)
        sys.exit(EXIT_TERMINATED if isinstance(e, RunTerminated) else EXIT_INTERRUPTED)
    finally:
        signal.signal(signal.SIGTERM, previous)
        store.release()
        record_provenance(store.run_dir)  # a checkpoint trained here: what was evaluated, even when stopped
    bar.close()
    return counts


def _print_outcome(prepared: Any, counts: dict[str, int]) -> None:
    """The sequential decision (if any), the run's success table, and the episodes that ended in errors."""
    from gdbench.report.aggregate import aggregate
    from gdbench.report.load import load_episodes
    from gdbench.report.pipeline import suite_summary

    store = prepared.store
    if prepared.decision is not None:
        from gdbench.report.sequential import summary_lines

        rule = store.meta["until_decided"]
        click.echo("\n".join(summary_lines(prepared.decision)).replace(
            f": {prepared.decision.pairs_saved} trials saved", ""))
        click.echo(f"ran {rule['trials_run']} of {rule['trials_planned']} trials: {rule['trials_saved']} saved"
                   + (f"; `gdbench run --resume {store.run_dir}` runs the rest" if rule["trials_saved"] else ""))
    agg = aggregate(load_episodes([store.run_dir]))
    click.echo(suite_summary(agg))
    if counts["errors"]:
        click.echo(f"{count(counts['errors'], 'episode')} ended with an error (not counted as failures; see 'error' in "
                   f"{store.episodes_path}). Run {'it' if counts['errors'] == 1 else 'them'} again with: gdbench run "
                   f"--resume {store.run_dir}", err=True)
        sys.exit(EXIT_EPISODE_ERRORS)


class RunTerminated(BaseException):
    """SIGTERM reached ``gdbench run``: stop like an interrupt (workers stopped, results kept)."""


EXIT_INTERRUPTED = 130  # 128 + SIGINT
EXIT_TERMINATED = 143  # 128 + SIGTERM
EXIT_EPISODE_ERRORS = 3  # the run finished, but some episodes ended in errors (resume runs them again)


def _counted(counts: dict[str, int]) -> str:
    return f"{counts['success']} succeeded, {counts['failures']} failed, {counts['errors']} ended in errors"


# ---------------------------------------------------------------------------- merge


@cli.command()
@click.argument("runs", nargs=-1, required=True, type=click.Path(exists=True, file_okay=False))
@click.option("--out", type=click.Path(file_okay=False), help="Results root of the merged run (default: results/).")
@click.option("--run-id", help="Name of the merged run (default: <time>-<suite>-<policy>-merged-<random>).")
def merge(runs: tuple[str, ...], out: str | None, run_id: str | None) -> None:
    """Merge shard runs (`gdbench run --shard I/N`) of one configuration into one run; episodes no shard
    finished are listed, and `gdbench run --resume` of the merged run runs them."""
    from gdbench.protocol.merge import merge_runs

    m = merge_runs([Path(r) for r in runs], Path(out) if out else results_dir(), run_id)
    shards = ", ".join(f"{s[0]}/{s[1]}" if s else "whole" for s in m.shards)
    click.echo(f"merged {count(len(runs), 'run')} (shards {shards}) into {m.store.run_dir}: "
               f"{count(m.episodes, 'episode')}"
               + (f", {count(m.duplicates, 'duplicate result')} dropped" if m.duplicates else ""))
    if m.missing:
        shown = ", ".join(f"{t} trial {i}" for t, i in m.missing[:8]) + (" ..." if len(m.missing) > 8 else "")
        click.echo(f"{count(len(m.missing), 'episode')} not finished by any shard: {shown}. Run "
                   f"{'it' if len(m.missing) == 1 else 'them'} with: "
                   f"gdbench run --resume {m.store.run_dir}")


@cli.command()
@click.argument("run_ref", metavar="RUN")
@click.option("--out", type=click.Path(file_okay=False), help="Results root a run id is looked up in (default: results/).")
def repair(run_ref: str, out: str | None) -> None:
    """Keep every valid episode of a run whose episodes.jsonl is damaged anywhere (not only a torn last
    line, which a resume repairs by itself): the damaged lines are set aside in
    episodes.jsonl.corrupt-<time> with their line numbers, and `gdbench run --resume RUN` re-runs their
    trials. RUN is a run folder or a run id under --out/runs/."""
    from gdbench.api import resolve_run_dir
    from gdbench.protocol.store import RunStore

    rdir = resolve_run_dir(run_ref, out)
    store = RunStore.open(rdir, repair=False, lock=True)
    try:
        kept, bad, aside = store.repair_damage()
    finally:
        store.release()
    if not bad:
        click.echo(f"{rdir}: nothing to repair ({count(kept, 'valid episode')})")
        return
    lines = ", ".join(map(str, bad[:10])) + (" ..." if len(bad) > 10 else "")
    click.echo(f"{rdir}: kept {count(kept, 'valid episode')}; set aside {count(len(bad), 'damaged line')} "
               f"(line {lines}) in {aside}. Re-run their trials with: gdbench run --resume {rdir}")


# ---------------------------------------------------------------------------- ablate


@cli.command()
@click.option("--spec", "spec_name", required=True, help="Ablation spec: a name in ablations/ or a .toml path.")
@click.option("--suite", "suites", multiple=True, help="Only these of the spec's suites (repeatable).")
@click.option("--task", "tasks", multiple=True, help="Only these tasks (repeatable; default: the spec's, else all).")
@click.option("--trials", type=int, callback=positive, help="Trials per task (default: the spec's, else the suite's).")
@click.option("--workers", type=int, callback=positive, help="Worker processes (default: all cores).")
@click.option("--out", type=click.Path(file_okay=False), help="Results root (default: results/).")
@click.option("--report-only", is_flag=True, help="Only build the grid from the runs that exist.")
@click.option("--train", "train_variants", is_flag=True,
              help="Train every variant (and, with the spec's seeds, every seed) first on --data, the same steps "
                   "and batch, then evaluate its checkpoint: natively (gdbench train; the variant's train kind, else "
                   "its switches, picks the objective), or with lerobot-train for train = \"lerobot:act\" / "
                   "\"lerobot:diffusion\" (through the lerobot card).")
@click.option("--data", "data_dir", type=click.Path(exists=True),
              help="With --train: the demos folder (gdbench demos; + gdbench sidecars for GaussianDream variants).")
@click.option("--steps", type=int, default=3000, show_default=True, callback=positive,
              help="With --train: action-loss steps per variant, the same for all (Stage I comes on top).")
@click.option("--threads", type=int, default=1, show_default=True, callback=positive,
              help="With --train: torch CPU threads.")
@click.option("--batch", "train_batch", type=int, default=DEFAULT_BATCH, show_default=True, callback=positive,
              help="With --train: samples per step, the same for every variant (native and lerobot-train), so "
                   "equal steps are equal samples seen.")
@click.option("--device", help="With --train: where to train (cpu, cuda, cuda:N, mps; default cpu); checked before "
              "anything runs.")
@click.option("--set", "model_sets", multiple=True, metavar="FIELD=VALUE",
              help="With --train: override a model size of the small preset (JSON value).")
@click.pass_context
def ablate(ctx: click.Context, spec_name: str, suites: tuple[str, ...], tasks: tuple[str, ...], trials: int | None,
           workers: int | None, out: str | None, report_only: bool, train_variants: bool, data_dir: str | None,
           steps: int, threads: int, model_sets: tuple[str, ...], device: str | None = None,
           train_batch: int = DEFAULT_BATCH) -> None:
    """Run (or resume) every variant of an ablation spec and print the grid as the paper does.

    With ``seeds = [...]`` in the spec each variant runs once per seed (trained per seed with --train):
    the grid shows the mean over seeds with a hierarchical bootstrap interval, and each variant's
    paired test against the base on the same trials (Holm across the variants); the provenance and
    loss curves of trained checkpoints are printed and written beside it."""
    from gdbench.paths import reference_dir
    from gdbench.report.ablation import load_spec
    from gdbench.report.pipeline import ablation_report

    if device is not None and not train_variants:
        raise click.UsageError("--device chooses where --train trains; give --train too (evaluation runs on the CPU)")
    spec = _checked_variants(load_spec(_spec_path(spec_name), EvalRequest.variant_settings()), suites, report_only)
    bad = [s for s in suites if s not in spec.suites]
    if bad:
        raise click.BadParameter(f"{', '.join(map(repr, bad))} {'is' if len(bad) == 1 else 'are'} not among the "
                                 f"spec's suites ({', '.join(spec.suites)})", param_hint="--suite")
    spec = dataclasses.replace(spec, suites=tuple(suites) or spec.suites, tasks=tuple(tasks) or spec.tasks,
                               trials=trials or spec.trials)
    root = Path(out) if out else results_dir()
    training = train_variants and not report_only
    if not train_variants and not report_only:
        _check_checkpoints_named(spec)
    model_cfg = None
    if training:
        if not data_dir:
            raise click.BadParameter("--train needs --data DIR (demos from gdbench demos, + gdbench sidecars for "
                                     "GaussianDream variants)",
                                     param_hint="--data")
        from gdbench.cli.training import check_device

        device = check_device(device or "cpu")  # before any training or evaluation starts
        model_cfg = model_config("small", model_sets)
    run_dirs = []
    for v0 in spec.variants:
        for seed in spec.run_seeds():
            v = v0
            if training:
                v = train_ablation_variant(spec.name, v0, Path(data_dir or "."), root, steps, threads, model_cfg,
                                           device=device or "cpu", seed=seed, train_overrides={"batch": train_batch})
            for suite in spec.suites:
                rdir = root / "runs" / spec.run_id(v.name, suite, seed)
                if not report_only:
                    _run_variant(ctx, spec, v, seed, suite, rdir, workers)
                if not report_only or (rdir / "run.json").is_file():
                    run_dirs.append(rdir)
    if not run_dirs:
        raise GdbenchError(f"no runs of ablation {spec.name!r} under {root / 'runs'}; run `gdbench ablate --spec "
                           f"{spec_name}` first")
    click.echo(ablation_report(spec, run_dirs, root / "ablations" / spec.name, reference_dir(),
                               provenance=trained_provenance(run_dirs)).output, nl=False)


def _check_checkpoints_named(spec: Any) -> None:
    """Without --train, a variant of a card that evaluates a checkpoint trained here (gaussiandream-native,
    lerobot) must name its checkpoint in its args: else a usage error saying that --train makes it."""
    from gdbench.report.ablation import TRAINED_CARDS

    missing = [(v.name, TRAINED_CARDS[Path(v.policy).stem]) for v in spec.variants
               if Path(v.policy).stem in TRAINED_CARDS and not v.args.get(TRAINED_CARDS[Path(v.policy).stem])]
    if missing:
        named = ", ".join(f"{name!r} (args.{param})" for name, param in missing)
        raise click.UsageError(f"{spec.path}: variant(s) {named} evaluate a checkpoint trained here and name none; "
                               f"train them with --train --data DEMOS (or set the checkpoint in the variant's args)")


def _spec_path(spec_name: str) -> Path:
    """An ablation spec's file: a .toml path, or a name in ablations/ (exit 2 with the names if there is none)."""
    from gdbench.paths import ablations_dir

    path = Path(spec_name)
    if path.suffix != ".toml":
        path = ablations_dir() / f"{spec_name}.toml"
        if not path.is_file():
            from gdbench.errors import UnknownNameError

            raise UnknownNameError("ablation spec", spec_name, [p.stem for p in ablations_dir().glob("*.toml")])
    return path


def _run_variant(ctx: click.Context, spec: Any, v: Any, seed: int | None, suite: str, rdir: Path,
                 workers: int | None) -> None:
    """Run (or resume) one variant (and seed) on one suite into ``rdir`` with ``gdbench run``; a run that
    exists with other trials or tasks than the ablation asks for is refused."""
    from gdbench.protocol.store import RunStore

    click.echo(f"== {spec.name}: variant {v.name}" + ("" if seed is None else f" seed {seed}") + f" on {suite}")
    if (rdir / "run.json").is_file():
        cfg = RunStore.open(rdir, repair=False).run_config  # read only: never repairs a run being written
        want_tasks = tuple(spec.tasks) if spec.tasks else None
        if (spec.trials and cfg.trials != spec.trials) or (want_tasks and cfg.tasks != want_tasks):
            raise GdbenchError(f"{rdir} exists with trials={cfg.trials}, tasks={list(cfg.tasks)}; this "
                               f"ablation asks for other ones. Delete that run or choose another --out")
        kept = {k: val for k, val in v.settings.items() if k not in RESUME_KEEPS}
        # (gdbench run records a native checkpoint's provenance in run.json)
        ctx.invoke(run, resume=str(rdir), out=str(rdir.parent.parent), workers=workers, **kept)
    else:
        ctx.invoke(run, suite=suite, tasks=spec.tasks, trials=spec.trials, policy=v.policy,
                   policy_args=tuple(f"{k}={json.dumps(val)}" for k, val in v.args.items()),
                   policy_seed=v.seed if seed is None else seed, workers=workers, out=str(rdir.parent.parent),
                   run_id=rdir.name, label=spec.label(v.name, seed), **v.settings)


def _provenance_of(card: str, ckpt: Path) -> dict[str, Any] | None:
    """The provenance of a checkpoint trained here (a native one: gdbench.models.gaussiandream.provenance;
    a LeRobot one: gdbench.policies.lerobot_train, of its training folder), or None when it cannot be read
    here (the module missing, the folder gone or not a checkpoint), with a warning."""
    from gdbench.errors import GdbenchError
    from gdbench.report.ablation import LEROBOT_CARD

    try:
        if card == LEROBOT_CARD:
            from gdbench.policies.lerobot import training_of
            from gdbench.policies.lerobot_train import provenance

            training = training_of(ckpt)  # None: a LeRobot checkpoint from elsewhere, no record to read
            return provenance(training) if training is not None else None
        from gdbench.models.gaussiandream.provenance import provenance as native

        return native(ckpt)
    except (ImportError, GdbenchError, OSError, ValueError) as e:
        click.echo(f"warning: no provenance for {ckpt}: {e}", err=True)
    return None


def record_provenance(rdir: Path) -> None:
    """Record in the ``run.json`` (``provenance``) of a run of a checkpoint trained here (natively, or by
    lerobot-train through ``gdbench ablate --train``) the provenance of the checkpoint it evaluated: its
    hash, the code and data that trained it, its budget and final losses (the per-step history stays
    with the checkpoint). Under the run's writer lock; a run another process is writing,
    or any other run, is left alone."""
    from gdbench.errors import RunLockedError, StoreError
    from gdbench.protocol.store import RUN_FILE, RunStore, atomic_write_text
    from gdbench.report.ablation import trained_checkpoint

    if not (rdir / RUN_FILE).is_file():
        return
    try:
        store = RunStore.open(rdir, repair=False, lock=True)
    except RunLockedError:
        return
    except StoreError as e:
        click.echo(f"warning: cannot record provenance in {rdir}: {e}", err=True)
        return
    try:
        trained = trained_checkpoint(store.meta)
        prov = _provenance_of(trained[0], Path(trained[1])) if trained is not None else None
        record = None if prov is None else {k: v for k, v in prov.items() if k != "history"}  # curves: in the checkpoint
        if record is not None and store.meta.get("provenance") != record:
            store.meta["provenance"] = record
            atomic_write_text(rdir / RUN_FILE, json.dumps(store.meta, indent=2, default=str) + "\n")
    finally:
        store.release()


def trained_provenance(run_dirs: list[Path]) -> dict[str, dict[str, Any]]:
    """Per checkpoint path, the provenance of the checkpoint each run of a trained card evaluated, read
    now: for runs whose run.json does not record it (made before ablate recorded it, or by ``gdbench
    run``), and for the loss curves (run.json holds none)."""
    from gdbench.protocol.store import RunStore
    from gdbench.report.ablation import trained_checkpoint

    out: dict[str, dict[str, Any]] = {}
    for rdir in run_dirs:
        trained = trained_checkpoint(RunStore.open(rdir, repair=False).meta)
        if trained is None or trained[1] in out:
            continue
        prov = _provenance_of(trained[0], Path(trained[1]))
        if prov is not None:
            out[trained[1]] = prov
    return out


def _checked_variants(spec: Any, suites: tuple[str, ...], report_only: bool) -> Any:
    """The spec with each variant's run settings checked by the request they become (forms, modes, a
    measured latency run's times) and its ``perturb`` in canonical order, each perturbation defined for
    every suite's family, before any variant runs (exit 2 naming the variant)."""
    from gdbench.families import family_of, load_suite
    from gdbench.suites.perturbations import check_family, keys, perturbation_set

    variants = []
    families: dict[str, str] = {}
    for v in spec.variants:
        settings = dict(v.settings)
        try:
            if isinstance(settings.get("latency_ms"), int | float) and not isinstance(settings["latency_ms"], bool):
                settings["latency_ms"] = str(settings["latency_ms"])  # latency_ms = 100 in TOML
            EvalRequest(policy=v.policy, **settings)
            if "latency_ms" in settings or "execution" in settings:
                from gdbench.protocol.latency import parse_latency

                parse_latency(settings.get("latency_ms"), settings.get("execution"), base=results_dir())
            ps = perturbation_set(settings.get("perturb") or ())
            if ps and not report_only:
                for suite in suites or spec.suites:
                    if suite not in families:
                        families[suite] = family_of(load_suite(suite)).name
                    check_family(ps, families[suite], suite)
        except (GdbenchError, TypeError) as e:
            raise click.BadParameter(f"{spec.path}: variant {v.name!r}: {e}", param_hint="--spec") from None
        if "perturb" in settings:
            settings["perturb"] = tuple(keys(ps))
        variants.append(dataclasses.replace(v, settings=settings))
    return dataclasses.replace(spec, variants=tuple(variants))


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
