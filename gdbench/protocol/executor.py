"""Executors: run a list of episodes serially or in a process pool, streaming results back.

Each worker builds a task's env once (and keeps the two most recent), creates the policy once,
and runs episodes handed to it in (task, trial) order; outcomes depend only on (suite version,
task, trial, policy, policy seed) because every episode restores its frozen state and re-seeds
its policy. Results arrive in completion order; the caller stores them as they come.

A job may ask for recordings (``video``, ``record``, into ``run_dir``): the worker then gives the
episode a :class:`gdbench.record.hook.RecordingHook`, which writes its files itself; the outcome
is the same with or without it.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
import traceback
from collections import OrderedDict
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from gdbench.protocol.results import EpisodeError, EpisodeResult

if TYPE_CHECKING:
    import numpy as np

    from gdbench.protocol.latency import Latency
    from gdbench.record.hook import RecordingHook
    from gdbench.sim.contract import TaskEnv
    from gdbench.suites.perturbations import Perturbation
    from gdbench.suites.spec import TaskSpec


@dataclass(frozen=True)
class Job:
    """Everything a worker needs to run an episode (picklable)."""

    suite: str
    suite_version: str
    suites_root: str | None
    task: str
    trial: int
    policy_name: str
    policy_adapter: str
    policy_params: tuple[tuple[str, object], ...]
    policy_seed: int
    run_dir: str | None = None  # where recordings go (needed when video or record is on)
    video: str = "none"  # none | failures | all
    video_max: int = 5  # videos kept per task (the lowest trials)
    record: str = "none"  # none | rerun
    # the validated task spec the run recorded (a worker never reloads the suite by name); None: by name
    task_spec: TaskSpec | None = None
    perturbations: tuple[str, ...] = ()  # the run's, "axis=level" (see gdbench.suites.perturbations)
    latency: Latency | None = None  # the run's modelled latency (None: sync, see gdbench.protocol.latency)

    def perturbation_set(self) -> tuple[Perturbation, ...]:
        from gdbench.suites.perturbations import perturbation_set

        return perturbation_set(self.perturbations)

    def recorder(self) -> RecordingHook | None:
        """The recording hook of this job's episode (``None`` when nothing is recorded, or when the
        recorders cannot be made: then a warning, and the episode runs unrecorded)."""
        if (self.video == "none" and self.record == "none") or self.run_dir is None:
            return None
        try:
            from gdbench.record.hook import make_hook

            return make_hook(self.run_dir, self.suite, self.task, self.trial, self.video, self.video_max,
                             self.record)
        except Exception as e:  # noqa: BLE001 - recording never costs a result
            print(f"gdbench: warning: no recording for {self.suite}/{self.task} trial {self.trial}: "
                  f"{type(e).__name__}: {e}", file=sys.stderr, flush=True)
            return None


class _Worker:
    def __init__(self) -> None:
        self.envs: OrderedDict[tuple[str, str, tuple[str, ...]], tuple[list[TaskEnv], TaskSpec, np.ndarray]] = \
            OrderedDict()
        self.policy = None
        self.policy_key: tuple | None = None

    def envs_for(self, job: Job, n: int = 1) -> tuple[list[TaskEnv], TaskSpec]:
        """``n`` envs of the job's task (built once, kept for the two most recent tasks)."""
        from gdbench.families import family_of, load_task_states, open_task
        from gdbench.protocol.perturb import scene_side

        key = (job.suite, job.task, job.perturbations)
        if key in self.envs:
            self.envs.move_to_end(key)
        else:
            while len(self.envs) >= 2:
                _, (old, _, _) = self.envs.popitem(last=False)
                for e in old:
                    e.close()
            if job.task_spec is not None:
                task = job.task_spec
                states = load_task_states(task, Path(job.suites_root) if job.suites_root else None)
            else:
                task, states = open_task(job.suite, job.task, job.suites_root)
            self.envs[key] = ([], task, states)
        envs, task, states = self.envs[key]
        if len(envs) < n:
            req = self.policy_for(job).requirements
            scene = scene_side(job.perturbation_set())
            extra = {"perturbations": scene} if scene else {}  # a clean run builds its envs as before
            while len(envs) < n:
                envs.append(family_of(task).build_env(task, init_states=states, cameras=req.cameras,
                                                      image_size=req.image_size, depth=req.depth,
                                                      privileged=req.privileged, **extra))
        return envs[:n], task

    def policy_for(self, job: Job):
        from gdbench.policies.registry import PolicyCard, make_policy

        key = (job.policy_name, job.policy_adapter, job.policy_params, job.policy_seed)
        if self.policy_key != key:
            if self.policy is not None:
                self.policy.close()
            card = PolicyCard(job.policy_name, job.policy_adapter, dict(job.policy_params))
            self.policy = make_policy(card, seed=job.policy_seed)
            self.policy_key = key
        return self.policy

    def run(self, jobs: list[Job]) -> list[EpisodeResult]:
        """Run a group of episodes of one task: one at a time, or (more than one) batched."""
        from gdbench.protocol.episode import run_episode, run_episodes_batched
        from gdbench.seeding import trial_seed

        first = jobs[0]
        try:
            envs, task = self.envs_for(first, len(jobs))
            policy = self.policy_for(first)
        except Exception as e:  # noqa: BLE001 - the episodes are recorded as harness errors
            err = EpisodeError(type(e).__name__, str(e), "harness", traceback.format_exc(limit=8))
            return [_error_result(job, err) for job in jobs]
        seeds = [trial_seed(j.suite, j.task, j.trial) for j in jobs]
        recorders = [j.recorder() for j in jobs]
        perturbations = first.perturbation_set()
        if len(jobs) == 1:
            return [run_episode(envs[0], policy, task, first.trial, first.policy_name, first.policy_seed,
                                scene_seed=seeds[0], recorder=recorders[0], perturbations=perturbations,
                                latency=first.latency)]
        return run_episodes_batched(envs, policy, task, [j.trial for j in jobs], first.policy_name,
                                    first.policy_seed, seeds, recorders, perturbations=perturbations,
                                    latency=first.latency)

    def close(self) -> None:
        for envs, _, _ in self.envs.values():
            for env in envs:
                env.close()
        self.envs.clear()
        if self.policy is not None:
            self.policy.close()


def _error_result(job: Job, error: EpisodeError) -> EpisodeResult:
    from gdbench.seeding import trial_seed

    return EpisodeResult(
        suite=job.suite, suite_version=job.suite_version, task=job.task, trial=job.trial,
        seed=trial_seed(job.suite, job.task, job.trial), init_state_hash="", policy=job.policy_name,
        policy_seed=job.policy_seed, success=False, steps=0, error=error, perturbations=job.perturbations,
    )


_WORKER: _Worker | None = None


def die_with_parent() -> None:
    """Ask Linux to end this process when the process that started it dies, however it dies (a
    SIGKILLed or out-of-memory driver leaves no worker behind holding its memory)."""
    if sys.platform.startswith("linux"):
        import ctypes
        import signal

        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
        if os.getppid() == 1:  # the driver died before the request took effect
            os._exit(1)


def _init_worker() -> None:
    global _WORKER
    import gdbench.sim  # noqa: F401 - GL backend selection before MuJoCo loads

    _WORKER = _Worker()


def _init_pool_worker() -> None:
    """A pool worker: it ends with the driver, and leaves Ctrl-C (sent to the whole terminal's
    process group) to the driver, which stops every worker itself."""
    import signal

    die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _init_worker()


def _run_group(group: list[Job]) -> list[EpisodeResult]:
    assert _WORKER is not None
    return _WORKER.run(group)


def _crash_result(job: Job, detail: str) -> EpisodeResult:
    return _error_result(job, EpisodeError("WorkerCrashed", detail, "harness"))


def prune_task_videos(run_dir: str | Path, suite: str, task: str, keep: int) -> list[Path]:
    """Keep the videos of a task's ``keep`` lowest trials (``--video failures``: call after each result).

    Workers write every failure's video; pruning by trial order in the main process makes the
    kept set independent of the worker count and of completion order.
    """
    from gdbench.paths import task_video_dir
    from gdbench.record.video import prune_videos

    return prune_videos(task_video_dir(run_dir, suite, task), keep)


def plan_groups(jobs: list[Job], batch: int = 1) -> list[list[Job]]:
    """Jobs in (suite, task, trial) order, grouped into the episodes run together: with ``batch``
    > 1, the trials of one task in the aligned blocks ``[k*batch, (k+1)*batch)``, so which
    episodes share a batched policy call depends on the plan, never on the worker count."""
    jobs = sorted(jobs, key=lambda j: (j.suite, j.task, j.trial))
    groups: list[list[Job]] = []
    for job in jobs:
        last = groups[-1][0] if groups else None
        if (batch > 1 and last is not None and (last.suite, last.task) == (job.suite, job.task)
                and last.trial // batch == job.trial // batch):
            groups[-1].append(job)
        else:
            groups.append([job])
    return groups


def run_jobs(jobs: list[Job], workers: int, batch: int = 1) -> Iterator[EpisodeResult]:
    """Run ``jobs`` and yield each result as soon as it is done (a batch's results together).

    With ``batch`` > 1 each worker runs up to ``batch`` episodes of a task at once and answers
    their policy queries with one batched call (see :func:`plan_groups`).

    A worker process that dies (a segfault in a renderer or a policy, the OOM killer) does not
    hang or end the run: the episodes it may have been running are retried one at a time in a
    fresh process, and the one that kills its process again is recorded as a ``WorkerCrashed``
    error. Every other episode is unaffected (each depends only on its own trial).
    """
    groups = plan_groups(jobs, batch)
    if workers <= 1 or len(groups) <= 1:
        _init_worker()
        assert _WORKER is not None
        try:
            for group in groups:
                yield from _WORKER.run(group)
        finally:
            _WORKER.close()
        return
    suspects: list[Job] = []
    yield from _pool_run(groups, min(workers, len(groups)), suspects)
    for job in suspects:  # isolate: one job per fresh process
        alone: list[Job] = []
        results = list(_pool_run([[job]], 1, alone))
        yield results[0] if results else _crash_result(
            job, "the worker process died while running this episode (twice, the second time alone)")


def _pool_run(groups: list[list[Job]], workers: int, suspects: list[Job]) -> Iterator[EpisodeResult]:
    """Run job groups in a pool, keeping 2 per worker in flight (in order, so each worker stays on
    one task); jobs in flight when the pool breaks are appended to ``suspects``."""
    ctx = mp.get_context("spawn")  # no GL context or MuJoCo state is ever forked
    pending = list(reversed(groups))
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_pool_worker)
    in_flight: dict[Future[list[EpisodeResult]], list[Job]] = {}
    try:
        while pending or in_flight:
            while pending and len(in_flight) < 2 * workers:
                group = pending.pop()
                in_flight[pool.submit(_run_group, group)] = group
            done, _ = wait(in_flight, return_when=FIRST_COMPLETED)
            broken = False
            for fut in done:
                group = in_flight.pop(fut)
                try:
                    yield from fut.result()
                except BrokenProcessPool:
                    suspects.extend(group)
                    broken = True
            if broken:  # every job still in flight died with the pool
                for g in in_flight.values():
                    suspects.extend(g)
                in_flight.clear()
                pool.shutdown(wait=False, cancel_futures=True)
                pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_pool_worker)
    except BaseException:  # an interrupt or a termination: stop every worker, leave nothing running
        stop_pool(pool)
        raise
    pool.shutdown(wait=True)


def stop_pool(pool: ProcessPoolExecutor, grace: float = 5.0) -> None:
    """Stop a pool now: its queued work cancelled, its workers terminated (killed if they do not end
    within ``grace`` seconds) and waited for, so no process outlives the run."""
    processes = list((getattr(pool, "_processes", None) or {}).values())  # None once shut down
    pool.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        if p.is_alive():
            p.terminate()
    for p in processes:
        p.join(grace)
        if p.is_alive():
            p.kill()
            p.join(grace)
