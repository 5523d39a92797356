"""gdbench's Python API: run an evaluation from Python with the CLI's executor, store and resume.

    import gdbench

    run = gdbench.evaluate(suite="libero_spatial", policy="scripted", tasks=["on_stove"], trials=5,
                           workers=2, out="results")
    run.success_rate, run.rates()["on_stove"], run.run_dir
    run = gdbench.evaluate(resume=run.run_dir)        # finish an interrupted run (as `gdbench run --resume`)

``gdbench run`` is a thin wrapper around :func:`prepare_run` and :meth:`PreparedRun.execute`; a
run made here is a run like any other (``gdbench report tables``, ``gdbench run --resume``).
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gdbench.errors import GdbenchError, PolicySetupError, SettingError, StoreError
from gdbench.fingerprint import fingerprint_text, served_fingerprint
from gdbench.paths import results_dir
from gdbench.protocol.config import Recording, RunConfig, SuiteProtocol
from gdbench.protocol.labels import checkpoint_record, default_label, policy_identity, server_record
from gdbench.protocol.latency import Latency, parse_latency
from gdbench.protocol.request import EvalRequest
from gdbench.protocol.results import EpisodeResult
from gdbench.protocol.sources import changed_sources, keep_sources, run_sources
from gdbench.protocol.store import RunStore, collect_versions, new_run_id

DEFAULT_VIDEO_MAX = 5


@dataclass(frozen=True)
class Run:
    """A finished (or interrupted) run: where it is, its configuration and every episode stored."""

    run_dir: Path
    config: RunConfig
    records: tuple[EpisodeResult, ...]

    @property
    def run_id(self) -> str:
        return self.run_dir.name

    def latest(self) -> dict[tuple[str, str, int], EpisodeResult]:
        """The current record of each (suite, task, trial): a re-run supersedes an earlier error."""
        return {r.key: r for r in self.records}

    @property
    def errors(self) -> int:
        return sum(r.error is not None for r in self.latest().values())

    @property
    def success_rate(self) -> float:
        """Successes over the episodes stored (errors count as episodes that did not succeed)."""
        latest = self.latest().values()
        return sum(r.success for r in latest) / len(latest) if latest else 0.0

    def rates(self) -> dict[str, tuple[int, int]]:
        """Per task: (successes, episodes)."""
        out: dict[str, tuple[int, int]] = {}
        for r in self.latest().values():
            s, n = out.get(r.task, (0, 0))
            out[r.task] = (s + int(r.success), n + 1)
        return out


@dataclass
class PreparedRun:
    """A validated run with its store created (or reopened), ready to execute the missing episodes."""

    store: RunStore
    config: RunConfig
    jobs: list[Any]  # gdbench.protocol.executor.Job, one per missing episode
    workers: int
    save_actions: bool
    resumed: bool
    done: int  # episodes already done (a resumed run)
    retried: int  # of the stored ones, those that ended with an error and run again
    policy_name: str = ""  # the card's name
    convention: str = "gdbench"  # the observation convention the policy is served
    executor: str = "pool"  # pool (this machine's processes) | ray (actors on a Ray cluster)
    ray_address: str | None = None  # the cluster (None: a new local one)
    until: Any = None  # gdbench.report.sequential.SequentialWatch: run in blocks until decided (see until_decided)
    until_run: str = ""  # the finished run A it compares with
    block_trials: int = 0  # trials per task in each block (0: enough for every worker)
    decision: Any = None  # the last SequentialResult recorded

    def execute(self, on_result: Callable[[EpisodeResult], None] | None = None) -> Run:
        """Run every missing episode, storing each as it finishes; ``on_result`` sees each one. With
        :func:`until_decided`, in blocks of trials in the fixed order until the comparison is decided."""
        try:
            if self.until is not None:
                self._run_until_decided(on_result)
            else:
                self._run(self.jobs, on_result)
                self._note_completion()
            self._note_queries()
        finally:
            self.store.release()
        return load_run(self.store.run_dir)

    def _run_until_decided(self, on_result: Callable[[EpisodeResult], None] | None) -> None:
        """Blocks of ``block_trials`` trials of every task (trial order, as the test consumes them);
        after each, the test over every pair available; no new block once decided (or at max pairs).
        Every episode run is stored: ``gdbench run --resume`` without the rule completes the run."""
        tasks = self.config.tasks
        m = self.block_trials or max(2, -(-2 * self.workers // len(tasks)))
        pending = {(j.task, j.trial): j for j in self.jobs}
        for start in range(0, self.config.trials, m):
            result = self.record_decision(m)
            if result.decided or result.truncated:
                return
            block = [pending[(t, i)] for i in range(start, start + m) for t in tasks if (t, i) in pending]
            if block:
                self._run(block, on_result)
        self.record_decision(m)

    def _note_completion(self) -> None:
        """A run stopped by ``until_decided`` and resumed without the rule: its run.json entry keeps the
        decision and says the rest of the plan ran after it (no trials saved any more)."""
        rule = self.store.meta.get("until_decided")
        if not rule or not self.jobs:
            return
        done = len(self.store.done_keys(include_errors=True))
        rule.update({"trials_run": done, "trials_saved": max(0, rule["trials_planned"] - done),
                     "resumed_after_decision": True})
        self._save_meta()

    def _note_queries(self) -> None:
        """run.json's ``queries``: p50 / p95 of the policy queries' measured times over every stored episode
        (``round_trip_ms`` as the runner timed them, ``server_ms`` as a policy server reported them), and the
        modelled latencies (``latency_ms``) of a run with latency; what ``measured:RUN`` replays."""
        from gdbench.protocol.latency import percentiles

        latest = {r.key: r for r in self.store.load()}.values()
        queries = {"round_trip_ms": percentiles([x for r in latest for x in r.query_ms])}
        server = [x for r in latest for x in r.query_server_ms]
        if server:
            queries["server_ms"] = percentiles(server)
        if self.config.latency.active:
            queries["latency_ms"] = percentiles([x for r in latest for x in r.latency_ms])
        if self.store.meta.get("queries") != queries:
            self.store.meta["queries"] = queries
            self._save_meta()

    def _save_meta(self) -> None:
        """run.json rewritten whole (atomically) with the store's metadata as it is now."""
        import json

        from gdbench.protocol.store import RUN_FILE, atomic_write_text

        atomic_write_text(self.store.run_dir / RUN_FILE, json.dumps(self.store.meta, indent=2) + "\n")

    def record_decision(self, block_trials: int = 0) -> Any:
        """The test over the pairs stored now, recorded in run.json (``until_decided``); returns it."""
        from gdbench.report.sequential import run_outcomes

        b = run_outcomes(self.store.run_dir)[4]
        result = self.decision = self.until.check(b)
        planned = len(self.config.planned())
        self.store.meta["until_decided"] = {
            "run_a": self.until_run, **result.to_json(), "order": "trial-major: trial 0 of every task, then trial 1, ...",
            "block_trials": block_trials, "trials_planned": planned, "trials_run": len(b),
            "trials_saved": planned - len(b)}
        self._save_meta()
        return result

    def _run(self, jobs: list[Any], on_result: Callable[[EpisodeResult], None] | None) -> None:
        from gdbench.protocol.executor import prune_task_videos, run_jobs

        rec = self.config.recording
        if self.executor == "ray":
            from gdbench.protocol.ray_executor import run_jobs_ray

            results = run_jobs_ray(jobs, self.workers, self.config.batch, self.ray_address)
        else:
            results = run_jobs(jobs, self.workers, self.config.batch)
        for result in results:
            if self.save_actions:
                self.store.save_actions(result)
            self.store.append(result)
            if rec.video == "failures":  # keep the lowest-trial failures, whatever order workers finish in
                prune_task_videos(self.store.run_dir, result.suite, result.task, rec.video_max)
            if on_result is not None:
                on_result(result)


def until_decided(prepared: PreparedRun, run_a: str | os.PathLike[str], *, alpha: float = 0.05, beta: float = 0.2,
                  effect: float = 0.1, max_pairs: int | None = None, block_trials: int | None = None) -> PreparedRun:
    """Make ``prepared`` (run B) stop once a sequential comparison with the finished run ``run_a`` of the
    same suite, tasks and trials is decided (:mod:`gdbench.report.sequential`: two one-sided Wald SPRTs
    on the discordant pairs, consumed in the fixed order). A refused comparison removes a new, empty run."""
    import shutil

    from gdbench.report.sequential import SequentialWatch, run_outcomes

    cfg, store = prepared.config, prepared.store
    try:
        if cfg.shard is not None:
            raise SettingError("until_decided", "a shard holds a slice of the plan, not the trial-ordered blocks a "
                                                "sequential test consumes; run --until-decided without --shard")
        a_dir = resolve_run_dir(run_a, store.run_dir.parent.parent)
        if a_dir.resolve() == store.run_dir.resolve():
            raise SettingError("until_decided", f"{a_dir} is this run; compare with another, finished run")
        id_a, suite_a, _, _, a = run_outcomes(a_dir)
        if suite_a != cfg.suite:
            raise SettingError("until_decided", f"run {id_a} evaluated {suite_a}, this run {cfg.suite}: not paired")
        watch = SequentialWatch(cfg.suite, cfg.tasks, cfg.trials, a, alpha=alpha, beta=beta, effect=effect,
                                max_pairs=max_pairs, what=f"run {id_a}")
    except (GdbenchError, ValueError) as e:
        store.release()
        if not prepared.resumed and not store.done_keys(include_errors=True):
            shutil.rmtree(store.run_dir, ignore_errors=True)
        if isinstance(e, ValueError):
            raise SettingError("until_decided", str(e)) from None
        raise
    prepared.until, prepared.until_run, prepared.block_trials = watch, str(a_dir), block_trials or 0
    return prepared


def load_run(run_dir: str | os.PathLike[str]) -> Run:
    """A stored run (its configuration and episodes)."""
    store = RunStore.open(run_dir, repair=False)
    return Run(store.run_dir, store.run_config, tuple(store.load()))


def resolve_run_dir(run: str | os.PathLike[str], out: str | os.PathLike[str] | None = None) -> Path:
    """A run given as its folder or as a run id under ``out/runs`` (default ``results/runs``)."""
    rdir = Path(run)
    if not (rdir / "run.json").is_file():
        candidate = (Path(out) if out else results_dir()) / "runs" / str(run)
        if (candidate / "run.json").is_file():
            return candidate
    return rdir


def _check_served_policy(store: RunStore, was: Mapping[str, Any], now: Mapping[str, Any]) -> None:
    """A resumed run of a served policy continues only with the policy its episodes ran: refused when the
    server now says it serves another; warned about (``RuntimeWarning``) when it gives no identity."""
    if not was.get("url"):
        return
    before = served_fingerprint(was.get("metadata") or {})
    after = served_fingerprint(now.get("metadata") or {})
    if not before:
        warnings.warn(f"{store.run_dir}: policy server {now.get('url', was['url'])} gives no identity (no policy, "
                      f"checkpoint or weights hash in its metadata), so gdbench cannot check that it still serves the "
                      f"policy this run's episodes ran; its numbers are unverifiable", RuntimeWarning, stacklevel=3)
        return
    if before != after:
        store.release()
        raise StoreError(f"cannot resume {store.run_dir}: its episodes so far ran the policy served as "
                         f"{fingerprint_text(before)}, and {now.get('url')} now serves {fingerprint_text(after)}; "
                         f"serve that policy again to finish the run, or start a new run")


def check_rerun() -> None:
    """Fail early, with the fix, when rerun recordings are asked for and rerun-sdk is missing."""
    try:
        import rerun  # noqa: F401
    except ImportError as e:
        raise GdbenchError(f"--record rerun needs rerun-sdk: pip install 'gdbench[record]' ({e})") from None


def prepare_run(request: EvalRequest | str | None = None, policy: str | None = None, /,
                **settings: Any) -> PreparedRun:
    """Validate an evaluation and create its store (or reopen ``resume``); nothing runs yet.

    ``request``: an :class:`~gdbench.protocol.request.EvalRequest`, or its settings as keywords (the
    suite and policy also positionally). Every mistake (an unknown suite, task or policy, more trials
    than are frozen, a policy that the suite's robot cannot serve, a perturbation its family does not
    define) is a :class:`GdbenchError` naming it, raised before any episode. ``perturb``:
    ``"axis=level"`` perturbations of every episode (see :mod:`gdbench.suites.perturbations`;
    ``None``: a new run is clean, a resumed run keeps its own, and refuses others). ``latency_ms``
    and ``execution``: the modelled inference latency and what the robot does meanwhile
    (:mod:`gdbench.protocol.latency`; ``None``: a new run is sync, a resumed run keeps its own, and
    refuses others). ``until_decided`` and ``stopping`` are applied by :func:`evaluate` (or
    :func:`until_decided`), not here.
    """
    from gdbench.families import family_of
    from gdbench.suites.perturbations import perturbation_set

    r = EvalRequest.of(request, policy, **settings)
    root = Path(r.out) if r.out else results_dir()
    asked = None if r.perturb is None else perturbation_set(r.perturb)
    timing = (None if r.latency_ms is None and r.execution is None
              else parse_latency(r.latency_ms, r.execution, base=root))
    if r.executor == "ray":
        from gdbench.protocol.ray_executor import _ray

        _ray()  # installed, or a clear error before anything is created
    go = _resumed(r, root, asked, timing) if r.resume is not None else _new(r, asked)
    _check_recording(go.recording)
    spec, suites_root, sources = _suite_and_sources(go)
    task_specs, n_trials = _checked_tasks(spec, go.tasks, go.trials, suites_root)
    family = family_of(spec)
    perturbations = go.perturbations or ()
    _check_perturbations(perturbations, family, spec.name, task_specs)
    req, batch, identity, server, checkpoint = _check_policy(go.card, family.name, go.batch or 1)
    n_workers = _checked_workers(r.workers)
    if go.store is None or go.cfg is None:
        config = RunConfig(
            suite=spec.name, suite_version=spec.version, tasks=tuple(t.name for t in task_specs), trials=n_trials,
            policy=r.label or default_label(go.card.name, go.card.params, identity, server),
            policy_card=go.card.path or r.policy, policy_adapter=go.card.adapter, policy_params=dict(go.card.params),
            policy_seed=go.policy_seed, workers=n_workers, settle_steps=spec.settle_steps,
            max_steps={t.name: t.max_steps for t in task_specs}, batch=batch,
            observation=req.record(),  # the convention (image orientation, size, state) the policy saw
            protocol=_protocol(spec), recording=go.recording, save_actions=go.save_actions is not False,
            sources=sources, shard=go.shard, policy_identity=identity, policy_server=server,
            policy_checkpoint=checkpoint, perturbations=tuple(p.key for p in perturbations),
            latency=timing or Latency())
        store = _create_store(root, r.run_id, config, family, go.card.name, go.shard)
        keep_sources(store.run_dir, sources)
    else:
        store = go.store
        _check_same_weights(store, go.cfg.policy_checkpoint, checkpoint)
        _check_served_policy(store, go.cfg.policy_server, server)
        config = dataclasses.replace(go.cfg, recording=go.recording)  # the run's own, recorded as now asked
    done = store.done_keys()
    return PreparedRun(store, config, _jobs(spec, suites_root, task_specs, go, config, store, done), n_workers,
                       go.save_actions is not False, r.resume is not None, len(done),
                       len(store.done_keys(include_errors=True)) - len(done), go.card.name, req.convention,
                       r.executor, r.ray_address)


def _protocol(spec: Any) -> SuiteProtocol:
    """The suite's protocol as a run records it: trials, tasks, groups."""
    return SuiteProtocol(spec.trials, tuple(spec.task_names), spec.groups, {t.name: t.group for t in spec.tasks
                                                                            if t.group})


@dataclass
class _Settings:
    """What a run goes with: the request's for a new run; for a resumed one its own (``store`` and ``cfg``,
    locked), with the recording and where its server lives as now asked."""

    suite: str
    tasks: tuple[str, ...]
    trials: int | None
    policy_seed: int
    card: Any  # the policy card with its parameters
    batch: int | None
    recording: Recording
    save_actions: bool | None
    shard: tuple[int, int] | None
    perturbations: tuple[Any, ...] | None  # parsed; None: none asked for (a new run is clean)
    store: RunStore | None = None
    cfg: RunConfig | None = None


def _new(r: EvalRequest, asked: tuple[Any, ...] | None) -> _Settings:
    from gdbench.policies.registry import load_card

    if not r.suite:
        raise GdbenchError("a suite is required (or resume a run); see `gdbench list suites`")
    card = load_card(r.policy).with_overrides(dict(r.policy_args))
    recording = Recording(r.video or "none", r.video_max or DEFAULT_VIDEO_MAX, r.record or "none")
    return _Settings(r.suite, r.tasks, r.trials, r.policy_seed, card, r.batch, recording, r.save_actions, r.shard,
                     asked)


def _resumed(r: EvalRequest, root: Path, asked: tuple[Any, ...] | None, timing: Latency | None) -> _Settings:
    """Reopen (and lock) the run to resume: its own settings; refused if the request changes one it keeps."""
    from gdbench.policies.registry import load_card
    from gdbench.suites.perturbations import perturbation_set

    assert r.resume is not None
    moved = dict(r.policy_args)  # where its server lives (EvalRequest refuses any other parameter)
    store = RunStore.open(resolve_run_dir(r.resume, root), lock=True)  # one writer: locked before any repair
    cfg = store.run_config
    if asked is not None and tuple(p.key for p in asked) != cfg.perturbations:
        store.release()
        raise SettingError("perturb", f"a resumed run keeps its perturbations "
                                      f"({', '.join(cfg.perturbations) or 'none: a clean run'}); it cannot "
                                      f"continue with {', '.join(p.key for p in asked) or 'none'}: start a new run")
    if timing is not None and (timing.model, timing.execution) != (cfg.latency.model, cfg.latency.execution):
        store.release()
        raise SettingError("latency_ms", f"a resumed run keeps its latency ({cfg.latency.label}); it cannot "
                                         f"continue with {timing.label}: start a new run")
    suite = cfg.sources["suite"]["path"] if "suite" in cfg.sources else cfg.suite  # the file it started from
    # the run's own parameters (where its server lives may have moved)
    card = dataclasses.replace(load_card(cfg.policy_card), params={**cfg.policy_params, **moved})
    recording = Recording(r.video or cfg.recording.video or "none",
                          r.video_max or cfg.recording.video_max or DEFAULT_VIDEO_MAX,
                          r.record or cfg.recording.record or "none")
    save_actions = cfg.save_actions if r.save_actions is None else r.save_actions
    return _Settings(suite, cfg.tasks, cfg.trials, cfg.policy_seed, card, cfg.batch, recording, save_actions,
                     cfg.shard, perturbation_set(cfg.perturbations), store, cfg)


def _suite_and_sources(go: _Settings) -> tuple[Any, str | None, dict[str, Any]]:
    """The suite, the folder its files come from, and the files the run depends on (hashed); a resumed
    run whose files changed since its episodes ran is refused."""
    from gdbench.families import load_suite
    from gdbench.families.init_states import manifest_path

    spec = load_suite(go.suite)
    suites_root = _suites_root(go.suite, spec.name)
    sources = run_sources(spec.path, manifest_path(spec.name, Path(suites_root) if suites_root else None),
                          go.card.path or None)
    if go.store is not None and go.cfg is not None:
        changed = changed_sources(go.store.run_dir, go.cfg.sources, sources)
        if changed:
            go.store.release()
            raise StoreError(f"cannot resume {go.store.run_dir}: " + "; ".join(changed) + ". Its episodes so far "
                             "ran with the recorded files: restore them to finish the run, or start a new run")
    return spec, suites_root, sources


def _check_recording(recording: Recording) -> None:
    """rerun-sdk, PyAV and its H.264 encoder when the run records, before any episode."""
    if recording.record == "rerun":
        check_rerun()
    if recording.video != "none":
        from gdbench.record.video import check_video

        check_video()


def _checked_tasks(spec: Any, tasks: tuple[str, ...], trials: int | None,
                   suites_root: str | None) -> tuple[list[Any], int]:
    """The tasks to run (validated specs, in order, once each) and the trials per task, each within the
    suite's trials and the task's frozen init states (checked now, not in a worker)."""
    from gdbench.families import load_task_states

    task_specs = [spec.task(t) for t in dict.fromkeys(tasks)] if tasks else list(spec.tasks)
    n_trials = trials or spec.trials
    for t in task_specs:
        if n_trials > t.trials:
            raise SettingError("trials", f"trials {n_trials}: {spec.name} has {t.trials} frozen trials per task")
        frozen = len(load_task_states(t, Path(suites_root) if suites_root else None))
        if n_trials > frozen:
            raise SettingError("trials", f"trials {n_trials}: {spec.name}/{t.name} has {frozen} frozen init states "
                                         f"(valid: 1 to {frozen}); freeze more with `gdbench plan --suite "
                                         f"{spec.name} --write` after raising its trials")
    return task_specs, n_trials


def _checked_workers(workers: int | None) -> int:
    n_workers = workers or os.cpu_count() or 1
    most = max_workers()
    if n_workers > most:
        raise SettingError("workers", f"workers {n_workers}: at most {most} on this machine ({os.cpu_count()} cores; "
                                      f"valid: 1 to {most})")
    return n_workers


def _create_store(root: Path, run_id: str | None, config: RunConfig, family: Any, card_name: str,
                  shard: tuple[int, int] | None) -> RunStore:
    """A new run's store (locked), with the versions of what it runs on."""
    versions: dict[str, Any] = dict(collect_versions())
    if family.external_versions is not None:  # its envs run in another interpreter: record its packages
        versions["benchmark"] = family.external_versions()
    shard_tag = f"-shard{shard[0]}of{shard[1]}" if shard else ""
    return RunStore.create(root, run_id or new_run_id(f"{config.suite}-{card_name}{shard_tag}"), config.to_json(),
                           versions=versions, lock=True)


def _check_same_weights(store: RunStore, was_record: Mapping[str, Any], checkpoint: Mapping[str, Any]) -> None:
    """Refuse to resume a run whose local checkpoint's weights changed since its episodes ran."""
    was, now = was_record.get("weights_sha256"), checkpoint.get("weights_sha256")
    if was and now != was:
        store.release()
        raise StoreError(f"cannot resume {store.run_dir}: its episodes so far ran the checkpoint whose weights "
                         f"hash to {was[:16]}, and {checkpoint.get('folder', 'the folder')} now holds "
                         f"{(now or 'none')[:16]}; restore those weights to finish the run, or start a new run")


def _jobs(spec: Any, suites_root: str | None, task_specs: list[Any], go: _Settings, config: RunConfig,
          store: RunStore, done: set[Any]) -> list[Any]:
    """The episodes still to run: every planned (task, trial) not yet done."""
    from gdbench.protocol.executor import Job

    card, recording = go.card, config.recording
    by_name = {t.name: t for t in task_specs}
    return [
        Job(spec.name, spec.version, suites_root, name, i, card.name, card.adapter,
            tuple(sorted(card.params.items())), config.policy_seed, str(store.run_dir), recording.video,
            recording.video_max, recording.record, task_spec=by_name[name],  # the validated spec, not a name
            perturbations=config.perturbations, latency=config.latency if config.latency.active else None)
        for name, i in config.planned() if (spec.name, name, i) not in done
    ]


def _check_perturbations(perturbations: tuple[Any, ...], family: Any, suite: str, tasks: list[Any]) -> None:
    """Refuse perturbations the suite's family does not define, ``language=paraphrase`` on tasks
    without paraphrases, and scene axes the family's env cannot apply (its constructor takes no
    ``perturbations``)."""
    import inspect

    from gdbench.protocol.perturb import check_tasks, scene_side
    from gdbench.suites.perturbations import check_family

    check_family(perturbations, family.name, suite)
    check_tasks(perturbations, tasks)
    scene = scene_side(perturbations)
    if scene:
        try:
            params = inspect.signature(family.env_class).parameters
        except (TypeError, ValueError):
            return
        if "perturbations" not in params and not any(p.kind is p.VAR_KEYWORD for p in params.values()):
            raise SettingError("perturb", f"the {family.name} envs do not apply scene perturbations yet "
                                          f"({', '.join(p.key for p in scene)})")


def max_workers() -> int:
    """The most worker processes a run may start here (four per core, at least 8): beyond it a typo."""
    return max(8, 4 * (os.cpu_count() or 1))


def _suites_root(suite: str, name: str) -> str | None:
    """The folder the run's workers read the suite and its init states from: a suite given as a
    ``.toml`` path its own folder (never the same-named suite of the suites folder), else
    ``$GDBENCH_SUITES_DIR`` (None: the default suites folder)."""
    path = Path(suite)
    if path.suffix != ".toml":
        return os.environ.get("GDBENCH_SUITES_DIR")
    if path.stem != name:
        raise SettingError("suite", f"{path}: a suite file given by path must be named after its suite "
                                    f"({name}.toml), so that the run's workers and its init states find it")
    return str(path.resolve().parent)


def _check_policy(card: Any, family: str, batch: int) -> tuple[Any, int, str, dict[str, Any], dict[str, Any]]:
    """Build the policy once to validate it (a remote one is reached), refuse one the family's robot
    cannot serve or that cannot batch; returns its requirements, the batch size, what it says it runs,
    its server and its checkpoint (see :mod:`gdbench.protocol.labels`)."""
    from gdbench.policies.base import Requirements
    from gdbench.policies.registry import make_policy
    from gdbench.policies.remote import DEFAULT_CAMERAS
    from gdbench.protocol.episode import check_policy_fits, supports_batching

    if card.adapter == "remote" and card.params.get("convention") in DEFAULT_CAMERAS:
        # a remote card says what it will ask for: refuse a suite that cannot give it before connecting
        conv = card.params["convention"]
        check_policy_fits(Requirements(cameras=tuple(card.params.get("cameras") or DEFAULT_CAMERAS[conv]),
                                       convention=conv), family)
    probe = make_policy(card)
    try:
        req = probe.requirements
        served = getattr(probe, "families", None)  # a policy that acts only in some families says which
        if served is not None and family not in served:
            noun = "family" if len(served) == 1 else "families"
            raise PolicySetupError(f"policy {card.name!r} ({card.adapter}) acts in the {', '.join(served)} suite "
                                   f"{noun}, not in {family!r}")
        check_policy_fits(req, family)
        if batch > 1 and not supports_batching(probe):
            raise SettingError("batch", f"batch {batch}: policy {card.name!r} ({card.adapter}) has no act_batch, so "
                                        f"its queries cannot be batched; run without batching")
        identity, server, checkpoint = policy_identity(probe), server_record(probe), checkpoint_record(probe)
    finally:
        probe.close()
    return req, batch, identity, server, checkpoint


def evaluate(request: EvalRequest | str | None = None, policy: str | None = None, /, *,
             on_result: Callable[[EpisodeResult], None] | None = None, **settings: Any) -> Run:
    """Evaluate a policy (a card name, a card path or ``module:factory``) on a suite.

    ``request``: an :class:`~gdbench.protocol.request.EvalRequest`, or its settings as keywords (the
    suite and policy also positionally): ``tasks`` (default: all) x ``trials`` (default: the suite's 50)
    frozen trials run on ``workers`` processes (default: every core); each episode is stored in
    ``out/runs/<run id>/`` as it finishes (``out`` defaults to ``results/``). ``policy_args`` override
    the card's parameters (Python values). ``resume`` (a run folder or id) runs only what is missing or
    ended with an error, with the run's own settings. ``label`` names the run's row in tables (default:
    the card's name with what tells its runs apart, see :mod:`gdbench.protocol.labels`; a resumed run
    keeps its own). ``perturb``: ``["camera=medium", "sensor=noise"]``, every episode's perturbations
    (trial i perturbed, paired with clean trial i; a resumed run keeps its own). ``latency_ms``
    (``180``, ``"lognormal:mean=180,p95=300"``, ``"measured:RUN"``) and ``execution`` (``sync`` |
    ``hold`` | ``async``): the world keeps moving while the policy thinks
    (:mod:`gdbench.protocol.latency`). ``until_decided`` (a finished run A of the same suite, tasks and
    trials): stop scheduling trials once the paired sequential comparison with A is decided;
    ``stopping`` its rule's keyword arguments (alpha, beta, effect, max_pairs, block_trials; see
    :func:`until_decided`). ``on_result`` sees each episode as it is stored. Returns the :class:`Run`
    with every stored episode.
    """
    r = EvalRequest.of(request, policy, **settings)
    prepared = prepare_run(r)
    if r.until_decided is not None:
        until_decided(prepared, r.until_decided, **r.stopping)
    return prepared.execute(on_result)
