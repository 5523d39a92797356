"""Executors: run a list of episodes serially or in a process pool, streaming results back.

Each worker builds a task's env once (and keeps the two most recent), creates the policy once,
and runs episodes handed to it in (task, trial) order; outcomes depend only on (suite version,
task, trial, policy, policy seed) because every episode restores its frozen state and re-seeds
its policy. Results arrive in completion order; the caller stores them as they come.
"""

from __future__ import annotations

import multiprocessing as mp
import traceback
from collections import OrderedDict
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path

from gdbench.protocol.results import EpisodeError, EpisodeResult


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


class _Worker:
    def __init__(self) -> None:
        self.envs: OrderedDict[tuple[str, str], tuple] = OrderedDict()
        self.policy = None
        self.policy_key: tuple | None = None

    def env_for(self, job: Job):
        from gdbench.sim.env import GdbenchEnv
        from gdbench.suites.init_states import load_task_states
        from gdbench.suites.spec import load_suite

        key = (job.suite, job.task)
        if key in self.envs:
            self.envs.move_to_end(key)
            return self.envs[key]
        while len(self.envs) >= 2:
            _, (old_env, _) = self.envs.popitem(last=False)
            old_env.close()
        root = Path(job.suites_root) if job.suites_root else None
        task = load_suite(job.suite, root).task(job.task)
        policy = self.policy_for(job)
        req = policy.requirements
        env = GdbenchEnv(task, init_states=load_task_states(task, root), cameras=req.cameras,
                         image_size=req.image_size, depth=req.depth, privileged=True)
        self.envs[key] = (env, task)
        return self.envs[key]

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

    def run(self, job: Job) -> EpisodeResult:
        from gdbench.protocol.episode import run_episode
        from gdbench.seeding import trial_seed

        try:
            env, task = self.env_for(job)
            policy = self.policy_for(job)
        except Exception as e:  # noqa: BLE001 - the episode is recorded as a harness error
            return EpisodeResult(
                suite=job.suite, suite_version=job.suite_version, task=job.task, trial=job.trial,
                seed=trial_seed(job.suite, job.task, job.trial), init_state_hash="", policy=job.policy_name,
                policy_seed=job.policy_seed, success=False, steps=0,
                error=EpisodeError(type(e).__name__, str(e), "harness", traceback.format_exc(limit=8)),
            )
        return run_episode(env, policy, task, job.trial, job.policy_name, job.policy_seed,
                           scene_seed=trial_seed(job.suite, job.task, job.trial))

    def close(self) -> None:
        for env, _ in self.envs.values():
            env.close()
        self.envs.clear()
        if self.policy is not None:
            self.policy.close()


_WORKER: _Worker | None = None


def _init_worker() -> None:
    global _WORKER
    import gdbench.sim  # noqa: F401 - GL backend selection before MuJoCo loads

    _WORKER = _Worker()


def _run_job(job: Job) -> EpisodeResult:
    assert _WORKER is not None
    return _WORKER.run(job)


def _crash_result(job: Job, detail: str) -> EpisodeResult:
    from gdbench.seeding import trial_seed

    return EpisodeResult(
        suite=job.suite, suite_version=job.suite_version, task=job.task, trial=job.trial,
        seed=trial_seed(job.suite, job.task, job.trial), init_state_hash="", policy=job.policy_name,
        policy_seed=job.policy_seed, success=False, steps=0,
        error=EpisodeError("WorkerCrashed", detail, "harness"),
    )


def run_jobs(jobs: list[Job], workers: int) -> Iterator[EpisodeResult]:
    """Run ``jobs`` and yield each result as soon as it is done.

    A worker process that dies (a segfault in a renderer or a policy, the OOM killer) does not
    hang or end the run: the episodes it may have been running are retried one at a time in a
    fresh process, and the one that kills its process again is recorded as a ``WorkerCrashed``
    error. Every other episode is unaffected (each depends only on its own trial).
    """
    jobs = sorted(jobs, key=lambda j: (j.suite, j.task, j.trial))
    if workers <= 1 or len(jobs) <= 1:
        _init_worker()
        assert _WORKER is not None
        try:
            for job in jobs:
                yield _WORKER.run(job)
        finally:
            _WORKER.close()
        return
    suspects: list[Job] = []
    yield from _pool_run(jobs, min(workers, len(jobs)), suspects)
    for job in suspects:  # isolate: one job per fresh process
        alone: list[Job] = []
        results = list(_pool_run([job], 1, alone))
        yield results[0] if results else _crash_result(
            job, "the worker process died while running this episode (twice, the second time alone)")


def _pool_run(jobs: list[Job], workers: int, suspects: list[Job]) -> Iterator[EpisodeResult]:
    """Run jobs in a pool, keeping 2 per worker in flight (in order, so each worker stays on one
    task); jobs in flight when the pool breaks are appended to ``suspects``."""
    ctx = mp.get_context("spawn")  # no GL context or MuJoCo state is ever forked
    pending = list(reversed(jobs))
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker)
    in_flight: dict[Future[EpisodeResult], Job] = {}
    try:
        while pending or in_flight:
            while pending and len(in_flight) < 2 * workers:
                job = pending.pop()
                in_flight[pool.submit(_run_job, job)] = job
            done, _ = wait(in_flight, return_when=FIRST_COMPLETED)
            broken = False
            for fut in done:
                job = in_flight.pop(fut)
                try:
                    yield fut.result()
                except BrokenProcessPool:
                    suspects.append(job)
                    broken = True
            if broken:  # every job still in flight died with the pool
                suspects.extend(in_flight.values())
                in_flight.clear()
                pool.shutdown(wait=False, cancel_futures=True)
                pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker)
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        for p in getattr(pool, "_processes", {}).values():
            p.terminate()
        raise
    pool.shutdown(wait=True)
