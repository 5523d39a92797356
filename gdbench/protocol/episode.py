"""The episode runner: reset to a trial, settle, query the policy when its chunk is used up, stop.

Cameras are rendered only at the steps whose frames a policy will read: the query steps, and
the steps ``offset`` before the next query for each frame-history offset. An exception in the
policy or the simulator ends the episode as an *error* (type and message recorded), never as a
plain failure.

Two optional policy hooks are used when a policy has them (other adapters need neither): its
``last_infer_ms`` after each ``act`` (the model time a policy server reported for that query, or
``None``), summed into the result's ``policy_server_time_s`` beside the round-trip ``policy_time_s``;
and ``end_episode(success)`` once the outcome is known (the remote adapter sends openpi's
``episode_end``). A failing ``end_episode`` is reported on stderr; the episode's result is kept.

An optional *recorder* (:class:`EpisodeRecorder`, e.g. :class:`gdbench.record.hook.RecordingHook`
for videos and rerun recordings) is called at the episode's start, at each policy query (raw
observation and action chunk), after each control step (``info`` with ``subgoals``) and at the end
(the :class:`EpisodeResult`). It only reads the simulation, so it never changes an outcome; an
exception it raises is reported on stderr and recording stops for that episode, the result is kept.
"""

from __future__ import annotations

import dataclasses
import sys
import time
import traceback
from collections.abc import Callable, Generator
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol

import numpy as np

from gdbench.families import family_of, get_family
from gdbench.policies.base import Policy, PolicyError, Requirements, TaskInfo, check_actions
from gdbench.policies.conventions import ConventionError, get_convention
from gdbench.protocol.latency import COMMITTED_KEY, DELAY_KEY, Latency, delay_steps
from gdbench.protocol.perturb import SensorStream, json_safe, perturbed_instruction, scene_side, sensor_stream
from gdbench.protocol.results import EpisodeError, EpisodeResult
from gdbench.seeding import policy_episode_seed, trial_seed
from gdbench.sim.contract import Facts, TaskEnv
from gdbench.suites.perturbations import Perturbation, keys
from gdbench.suites.spec import TaskSpec


def task_info(task: TaskSpec, seed: int = 0, trial: int = -1, facts: Facts | None = None) -> TaskInfo:
    """The :class:`TaskInfo` of a task (goal and object geometry, for policies), for the concrete
    task the trial resolves to (a kitchen trial: its scene, object and instruction); ``facts``: the
    goal and geometry the env measured in its own scene (``TaskEnv.task_facts``), else the spec's."""
    family = family_of(task)
    task = family.resolve(task, trial)
    goal, objects = facts if facts is not None else (task.goal_terms(), task.object_facts())
    return TaskInfo(task.suite, task.name, task.instruction, goal, objects, seed, trial,
                    task.external_env, family.robot.action_dim, family.name)


class _Frames:
    """Frames of the current episode, rendered only at the steps that will be read."""

    def __init__(self, env: TaskEnv, cameras: tuple[str, ...], offsets: tuple[int, ...]) -> None:
        self.env, self.cameras, self.offsets = env, cameras, tuple(sorted(set(offsets), reverse=True))
        self.frames: dict[int, dict[str, np.ndarray]] = {}
        self.needed: set[int] = set()

    def maybe_capture(self, step: int) -> None:
        if self.cameras and step in self.needed and step not in self.frames:
            self.capture(step)

    def capture(self, step: int) -> dict[str, np.ndarray]:
        obs = self.env.observe(self.cameras)
        self.frames[step] = {k: v for k, v in obs.items() if k.endswith(("_image", "_depth"))}
        return obs

    def plan(self, query_step: int, executed: int) -> None:
        nxt = query_step + executed
        self.needed.update(nxt - o for o in self.offsets if nxt - o >= 0)
        for s in [s for s in self.frames if s < nxt - max(self.offsets)]:
            del self.frames[s]  # never read again

    def slots(self, step: int) -> list[int]:
        """The step of each frame the history stack of ``step`` holds, oldest first."""
        if len(self.offsets) == 1 and self.offsets[0] == 0:
            return [step]
        avail = sorted(self.frames)
        out = []
        for o in self.offsets:  # oldest first
            earlier = [s for s in avail if s <= step - o]
            out.append(earlier[-1] if earlier else avail[0])  # pad with the earliest available frame
        return out

    def stacked(self, step: int) -> dict[str, np.ndarray]:
        if len(self.offsets) == 1 and self.offsets[0] == 0:
            return self.frames[step]
        out: dict[str, list[np.ndarray]] = {}
        for s in self.slots(step):
            for k, v in self.frames[s].items():
                out.setdefault(k, []).append(v)
        return {k: np.stack(v) for k, v in out.items()}


class Query(NamedTuple):
    """What an episode asks its driver: ``reset`` (``payload`` the :class:`TaskInfo`) or ``act`` (``payload``
    the observation, already encoded by the policy's convention)."""

    kind: str
    payload: Any


class Reply(NamedTuple):
    """What a driver sends back: the policy's answer (None for a reset), the seconds it took as the driver
    timed it, and the model time a policy server reported for it (ms; None if none). A plain tuple in this
    order is taken too."""

    value: Any
    seconds: float
    server_ms: float | None = None


class EpisodeRecorder(Protocol):
    """What the runner tells a recorder (videos, rerun): it reads the env, never steps it."""

    def start(self, env: TaskEnv, task: TaskSpec, trial: int) -> None: ...

    def on_query(self, env: TaskEnv, step: int, obs: dict[str, Any], actions: np.ndarray) -> None: ...

    def on_step(self, env: TaskEnv, step: int, action: np.ndarray, info: dict[str, Any]) -> None: ...

    def finish(self, env: TaskEnv, result: EpisodeResult) -> None: ...


class _Guarded:
    """Calls a recorder, and after its first exception stops calling it (reported on stderr)."""

    def __init__(self, recorder: EpisodeRecorder | None, where: str) -> None:
        self.recorder, self.where = recorder, where

    def __call__(self, method: str, *args: Any) -> None:
        if self.recorder is None:
            return
        try:
            getattr(self.recorder, method)(*args)
        except Exception as e:  # noqa: BLE001 - recording never decides an episode
            print(f"gdbench: warning: recording of {self.where} stopped in {method} ({type(e).__name__}: {e}); "
                  f"the episode result is kept", file=sys.stderr, flush=True)
            self.recorder = None


def episode_steps(
    env: TaskEnv,
    req: Requirements,
    task: TaskSpec,
    trial: int,
    policy_name: str,
    policy_seed: int = 0,
    scene_seed: int = 0,
    on_step: Callable[[TaskEnv, dict[str, Any]], None] | None = None,
    recorder: EpisodeRecorder | None = None,
    perturbations: tuple[Perturbation, ...] = (),
    latency: Latency | None = None,
) -> Generator[Query, Reply, EpisodeResult]:
    """One episode as a generator of policy queries, so one driver can run many at once.

    It yields a :class:`Query`, ``reset`` (its TaskInfo) once and then ``act`` (the observation encoded
    by the policy's convention) whenever the action chunk is used up; the driver sends back a
    :class:`Reply` or throws the policy's exception into it. It returns the :class:`EpisodeResult`,
    which depends only on its own replies, never on the episodes a driver runs beside it. ``recorder``
    sees the episode as it goes (module docstring); ``perturbations``: the run's (the env applies the
    scene ones, the runner the language and sensor ones: :mod:`gdbench.protocol.perturb`); ``latency``:
    modelled inference latency (:mod:`gdbench.protocol.latency`; None or sync: the world waits).
    """
    t_start = time.perf_counter()
    seed = policy_episode_seed(policy_seed, task.suite, task.name, trial)
    progress, steps, success = _Progress(), 0, False
    record = _Guarded(recorder, f"{task.suite}/{task.name} trial {trial}")
    detail: dict[str, Any] = {}
    init_hash, facts, error = _restore(env, req, task, trial, perturbations, progress, record, detail)
    info = task_info(task, seed, trial, facts)
    sensor = sensor_stream(task, trial, perturbations)
    clock = _Clock(latency, family_of(task).robot.hold_action, family_of(task).robot.control_hz,
                   trial_seed(task.suite, task.name, trial)) if latency is not None and latency.active else None
    info, told = _instruction(task, trial, info, perturbations, detail)
    if error is None:
        try:
            progress.policy_time += Reply(*(yield Query("reset", info))).seconds
        except Exception as e:  # noqa: BLE001
            error = EpisodeError(type(e).__name__, str(e), "policy", traceback.format_exc(limit=8))
    if error is None:
        success, error = yield from _settle_and_act(env, req, task, progress, on_step, record, told, sensor, clock)
        steps = env.steps
    if sensor:
        detail[sensor.perturbation.key] = json_safe(sensor.detail())
    result = EpisodeResult(
        suite=task.suite, suite_version=task.suite_version, task=task.name, trial=trial, seed=scene_seed,
        init_state_hash=init_hash, policy=policy_name, policy_seed=policy_seed, success=success and error is None,
        steps=steps, subgoals=progress.truth, subgoals_ever=progress.ever,
        wall_time_s=time.perf_counter() - t_start, policy_time_s=progress.policy_time, policy_calls=progress.calls,
        policy_server_time_s=progress.server_ms / 1000 if progress.server_calls else None,
        policy_server_calls=progress.server_calls, final_state_hash=env.state_hash() if error is None else "",
        error=error, instruction=info.instruction, perturbations=tuple(keys(perturbations)),
        perturbation_detail=detail,
        actions=np.array(progress.executed, dtype=np.float64).reshape(-1, env.action_space.shape[0]),
        query_ms=tuple(progress.query_ms), query_server_ms=tuple(progress.query_server_ms),
        latency_ms=tuple(clock.ms) if clock is not None else (),
        delay_steps=tuple(clock.steps) if clock is not None else ())
    record("finish", env, result)
    return result


def _instruction(task: TaskSpec, trial: int, info: TaskInfo, perturbations: tuple[Perturbation, ...],
                 detail: dict[str, Any]) -> tuple[TaskInfo, str | None]:
    """The TaskInfo with the instruction the policy is told, and that instruction when a language perturbation
    changed it (None: the task's own); what it applied goes into ``detail``."""
    told, applied = perturbed_instruction(family_of(task).resolve(task, trial), trial, info.instruction,
                                          perturbations)
    if not applied:
        return info, None
    detail.update(applied)
    return dataclasses.replace(info, instruction=told), told


def _restore(env: TaskEnv, req: Requirements, task: TaskSpec, trial: int, perturbations: tuple[Perturbation, ...],
             progress: _Progress, record: _Guarded, detail: dict[str, Any]) -> tuple[str, Any, EpisodeError | None]:
    """Restore the trial's frozen scene: its init-state hash, the task facts the policy will be told, and the
    simulator's error if it failed (recorded as an error, never a failure); a scene perturbation's detail goes
    into ``detail``."""
    init_hash = ""
    try:
        if task.settle_steps == 0 and req.cameras:
            env.will_observe(tuple(req.cameras))  # the first query reads the restored frame
        progress.saw(env.restore_trial({"trial": trial})["subgoals"])  # else no render: nothing reads this frame
        init_hash = env.init_state_hash
        facts = env.task_facts()
        if scene_side(perturbations):
            detail.update(json_safe(env.perturbation_detail()))
        record("start", env, task, trial)
        return init_hash, facts, None
    except Exception as e:  # noqa: BLE001 - recorded as an error, never a failure
        return init_hash, None, EpisodeError(type(e).__name__, str(e), "simulator", traceback.format_exc(limit=8))


@dataclass
class _Progress:
    """What an episode has done so far: what its result reports."""

    truth: dict[str, bool] = field(default_factory=dict)  # each subgoal now
    ever: dict[str, bool] = field(default_factory=dict)  # each subgoal at any step
    executed: list[np.ndarray] = field(default_factory=list)
    policy_time: float = 0.0
    calls: int = 0
    server_ms: float = 0.0  # model time the policy's server reported, over the queries that reported it
    server_calls: int = 0
    query_ms: list[float] = field(default_factory=list)  # each query's time as the runner measured it
    query_server_ms: list[float] = field(default_factory=list)  # the model times a policy server reported

    def answered(self, answer: Reply) -> None:
        """Count a query's reply."""
        self.policy_time += answer.seconds
        self.calls += 1
        self.query_ms.append(round(answer.seconds * 1000, 3))
        if answer.server_ms is not None:
            self.server_ms += answer.server_ms
            self.server_calls += 1
            self.query_server_ms.append(round(answer.server_ms, 3))

    def saw(self, truth: dict[str, bool]) -> None:
        self.truth = truth
        for k, v in truth.items():
            self.ever[k] = self.ever.get(k, False) or v


class _Clock:
    """The modelled time of one episode's queries: how long each is in flight, what the robot does
    meanwhile and which actions of its answer then run (see :mod:`gdbench.protocol.latency`).

    ``async`` is an asynchronous client with one query in flight: query k, sent at step s, answers
    ``B`` at s + d; the robot runs ``B[i]`` at step s + i from then on, until the next answer
    replaces it. The next query is sent at s + max(replan_every, d), so while it is in flight the
    robot runs ``B[max(replan_every, d):]`` (the committed prefix), then holds if that runs out."""

    def __init__(self, latency: Latency, hold: Callable[[np.ndarray | None], np.ndarray], control_hz: float,
                 scene_seed: int) -> None:
        self.mode, self.hold, self.hz = latency.execution, hold, control_hz
        self.draws = latency.draws(scene_seed)
        self.answer: np.ndarray | None = None  # async: the last answer and the step its query was sent
        self.sent_at = 0
        self.ms: list[float] = []  # each query's latency
        self.steps: list[int] = []  # and the control steps it was in flight

    def in_flight(self, progress: _Progress, t: int) -> list[np.ndarray]:
        """The actions the robot executes while the query sent at step ``t`` is in flight (the committed
        prefix): holds (``hold``), or what the last answer has for those steps and then holds (``async``)."""
        ms = next(self.draws)
        d = delay_steps(ms, self.hz)
        self.ms.append(round(ms, 3))
        self.steps.append(d)
        out: list[np.ndarray] = []
        if self.mode == "async" and self.answer is not None:
            out = list(self.answer[t - self.sent_at: t - self.sent_at + d])
        last = out[-1] if out else (progress.executed[-1] if progress.executed else None)
        return out + [self.hold(last) for _ in range(d - len(out))]

    def executed(self, actions: np.ndarray, t: int, delay: int, replan_every: int) -> list[np.ndarray]:
        """The answer's actions that run once it arrives ``delay`` steps after step ``t``, until the next
        query: its first ``replan_every`` (``hold``), or those of steps t + delay .. t + replan_every - 1,
        whose time has not passed (``async``; none when the query took longer than that)."""
        if self.mode != "async":
            return list(actions[:replan_every])
        self.answer, self.sent_at = actions, t
        return list(actions[delay:replan_every])


def _settle_and_act(env: TaskEnv, req: Requirements, task: TaskSpec, progress: _Progress,
                    on_step: Callable[[TaskEnv, dict[str, Any]], None] | None, record: _Guarded,
                    instruction: str | None = None, sensor: SensorStream | None = None,
                    clock: _Clock | None = None) -> Generator[Query, Reply, tuple[bool, EpisodeError | None]]:
    """Settle with the robot's no-op action, then step the policy's chunks until the episode ends;
    returns (success, error). An exception is an error of the policy or of the simulator,
    whichever was running. ``instruction``: what the policy is told instead of the task's;
    ``sensor``: what degrades the images it receives (see :mod:`gdbench.protocol.perturb`);
    ``clock``: the modelled latency of each query (None: the world waits for every answer)."""
    convention = get_convention(req.convention)
    frames = _Frames(env, tuple(req.cameras), tuple(req.history))
    chunk: list[np.ndarray] = []
    ended = False
    where = "simulator"  # what is running: an exception is an error of the policy or of the simulator
    cameras = tuple(req.cameras)
    try:
        for k in range(task.settle_steps):
            if cameras and k == task.settle_steps - 1:
                env.will_observe(cameras)  # the first query reads the frame after settling
            _, ended, _, info = env.advance(env.noop_action)  # terminated: the task succeeded while settling
        t = 0  # policy step counter (after settling)
        while not ended:
            if not chunk:
                where = "policy"
                obs = _observation(env, req, frames, t)
                if instruction is not None:
                    obs["instruction"] = instruction
                sent = convention.encode(obs)
                if sensor is not None and req.cameras:
                    sent = sensor.apply(sent, t, frames.slots(t), convention.camera_keys.values())
                committed = clock.in_flight(progress, t) if clock is not None else []
                if committed:  # the policy is told what executes while it thinks (real-time chunking)
                    sent[DELAY_KEY] = len(committed)
                    sent[COMMITTED_KEY] = np.array(committed, dtype=np.float64)
                answer = Reply(*(yield Query("act", sent)))
                actions = check_actions(answer.value, env.action_space.shape[0])
                progress.answered(answer)
                chunk = committed + (clock.executed(actions, t, len(committed), req.replan_every)
                                     if clock is not None else list(actions[: req.replan_every]))
                record("on_query", env, t, obs, actions)
                frames.plan(t, len(chunk))
                where = "simulator"
            action = chunk.pop(0)
            progress.executed.append(action)
            if cameras and (not chunk or t + 1 in frames.needed) and env.steps + 1 < env.max_episode_steps:
                env.will_observe(cameras)  # a query, or a frame of its history, reads the frame after this step
            _, term, trunc, info = env.advance(action)
            t += 1
            progress.saw(info["subgoals"])
            if on_step is not None:
                on_step(env, info)
            record("on_step", env, t, action, info)
            ended = term or trunc
            if not ended:
                frames.maybe_capture(t)
        return bool(info["success"]), None
    except Exception as e:  # noqa: BLE001
        return False, EpisodeError(type(e).__name__, str(e), where, traceback.format_exc(limit=8))


def _observation(env: TaskEnv, req: Requirements, frames: _Frames, t: int) -> dict[str, Any]:
    """The observation at policy step ``t``: state, the frames the policy reads (rendered only
    now, or earlier for its history), privileged state only if it asks for it."""
    obs = env.observe(cameras=())
    if req.cameras:
        if t not in frames.frames:
            frames.capture(t)
        obs.update(frames.stacked(t))
    if not req.privileged:
        obs.pop("privileged", None)
    return obs


def run_episode(
    env: TaskEnv,
    policy: Policy,
    task: TaskSpec,
    trial: int,
    policy_name: str,
    policy_seed: int = 0,
    scene_seed: int = 0,
    on_step: Callable[[TaskEnv, dict[str, Any]], None] | None = None,
    recorder: EpisodeRecorder | None = None,
    perturbations: tuple[Perturbation, ...] = (),
    latency: Latency | None = None,
) -> EpisodeResult:
    """Run one episode of ``task`` from frozen trial ``trial`` and return its typed result
    (``perturbations``, ``latency``: the run's, see :func:`episode_steps`)."""
    if policy.requirements.privileged and not env.privileged:
        raise ValueError("the policy reads privileged state (object poses), which this env does not give: "
                         "build it with privileged=True (gym.make(..., privileged=True))")
    gen = episode_steps(env, policy.requirements, task, trial, policy_name, policy_seed, scene_seed, on_step,
                        recorder, perturbations, latency)
    reply: Reply | None = None
    exc: BaseException | None = None
    while True:
        try:
            kind, payload = _resume(gen, reply, exc)
        except StopIteration as stop:
            end_episode(policy, stop.value)
            return stop.value
        reply, exc = None, None
        t0 = time.perf_counter()
        try:
            out = policy.reset(payload) if kind == "reset" else policy.act(payload)
        except Exception as e:  # noqa: BLE001 - thrown into the episode, which records it
            exc = e
            continue
        seconds = time.perf_counter() - t0
        reply = Reply(out, seconds) if kind == "reset" else Reply(out, seconds, server_ms(policy))


def server_ms(policy: Any) -> float | None:
    """The model time the policy's server reported for its last query (``last_infer_ms``), if any."""
    ms = getattr(policy, "last_infer_ms", None)
    return float(ms) if isinstance(ms, (int, float)) and not isinstance(ms, bool) else None


def end_episode(policy: Any, result: EpisodeResult) -> None:
    """Call the policy's optional ``end_episode(success)``; a failure is reported, never the result's."""
    hook = getattr(policy, "end_episode", None)
    if not callable(hook):
        return
    try:
        hook(result.success)
    except Exception as e:  # noqa: BLE001 - the episode is over: its result stands
        print(f"gdbench: warning: the policy's end_episode failed after {result.suite}/{result.task} trial "
              f"{result.trial} ({type(e).__name__}: {e}); the episode result is kept", file=sys.stderr, flush=True)


def _resume(gen: Generator[Query, Reply, EpisodeResult], reply: Reply | None,
            exc: BaseException | None) -> Query:
    """The episode's next request after ``reply`` (or after the policy raised ``exc``)."""
    if exc is not None:
        return gen.throw(exc)
    return next(gen) if reply is None else gen.send(reply)


def check_policy_fits(req: Requirements, family: str = "libero") -> None:
    """Refuse a policy whose convention, cameras or state this suite family's robot cannot give
    (the family's record says which robot and which conventions; see :mod:`gdbench.families`)."""
    record = get_family(family)
    get_convention(req.convention).check(req, record.robot.cameras, record.robot.state_dim)
    size = record.robot.image_size
    if size is not None and req.cameras and req.image_size != size:
        raise ConventionError(f"the {record.name} suites render at {size} x {size}, as their protocol fixes; this "
                              f"policy asks for {req.image_size} (ask for image_size {size}: the libero convention "
                              f"then resizes with padding to 224, as openpi's client does)")
    if req.convention not in record.conventions:
        raise ConventionError(f"observation convention {req.convention!r} cannot be served by the {record.name} "
                              f"suites ({record.robot.name}); they serve: {', '.join(record.conventions)}")


def supports_batching(policy: Any) -> bool:
    """Whether a policy answers many episodes' queries in one call (``act_batch``)."""
    return callable(getattr(policy, "act_batch", None))


def run_episodes_batched(
    envs: list[TaskEnv],
    policy: Any,
    task: TaskSpec,
    trials: list[int],
    policy_name: str,
    policy_seed: int = 0,
    scene_seeds: list[int] | None = None,
    recorders: list[EpisodeRecorder | None] | None = None,
    perturbations: tuple[Perturbation, ...] = (),
    latency: Latency | None = None,
) -> list[EpisodeResult]:
    """Run one episode per env at once, answering all their queries with one ``act_batch`` call.

    The policy's batched form is ``act_batch(obs_list, tasks, states) -> list of chunks``, where
    ``states[i]`` is what ``batch_state(task)`` returned at episode i's start (its per-episode
    state, e.g. a noise generator). Each episode steps its own env and reads only its own reply,
    so outcomes are those of unbatched runs for any policy whose replies do not depend on the
    other members of the batch. ``recorders[i]`` (optional) records episode i.
    """
    assert len(envs) == len(trials)
    seeds = scene_seeds or [0] * len(trials)
    recs = recorders or [None] * len(trials)
    batch = _Batch([episode_steps(env, policy.requirements, task, trial, policy_name, policy_seed, s, recorder=r,
                                  perturbations=perturbations, latency=latency)
                    for env, trial, s, r in zip(envs, trials, seeds, recs, strict=True)])
    make_state = getattr(policy, "batch_state", None)  # optional: a policy without per-episode state has none
    while batch.pending:
        batch.answer_resets(make_state)
        batch.answer_acts(policy)
    return [r for r in batch.results if r is not None]


class _Batch:
    """The episodes of one batched call: each one's generator, its pending query, its TaskInfo and the
    policy's per-episode state, and its result once it has ended."""

    def __init__(self, gens: list[Generator[Query, Reply, EpisodeResult]]) -> None:
        self.gens = gens
        self.results: list[EpisodeResult | None] = [None] * len(gens)
        self.tasks: list[TaskInfo | None] = [None] * len(gens)
        self.states: list[Any] = [None] * len(gens)
        self.pending: dict[int, Query] = {}
        for i in range(len(gens)):
            self.advance(i)

    def advance(self, i: int, reply: Reply | None = None, exc: BaseException | None = None) -> None:
        try:
            self.pending[i] = _resume(self.gens[i], reply, exc)
        except StopIteration as stop:
            self.pending.pop(i, None)
            self.results[i] = stop.value

    def answer_resets(self, make_state: Callable[[TaskInfo], Any] | None) -> None:
        for i, (kind, payload) in list(self.pending.items()):
            if kind != "reset":
                continue
            t0 = time.perf_counter()
            try:
                self.tasks[i] = payload
                self.states[i] = make_state(payload) if make_state is not None else None
            except Exception as e:  # noqa: BLE001
                self.advance(i, exc=e)
                continue
            self.advance(i, Reply(None, time.perf_counter() - t0))

    def answer_acts(self, policy: Any) -> None:
        """Every pending ``act`` in one ``act_batch`` call, its time shared alike; a failed call is each
        episode's error."""
        asking = [i for i, (kind, _) in self.pending.items() if kind == "act"]
        if not asking:
            return
        t0 = time.perf_counter()
        try:
            replies = list(policy.act_batch([self.pending[i].payload for i in asking], [self.tasks[i] for i in asking],
                                            [self.states[i] for i in asking]))
            if len(replies) != len(asking):
                raise PolicyError(f"act_batch returned {len(replies)} replies for {len(asking)} observations")
        except Exception as e:  # noqa: BLE001 - every episode in the call records the error
            for i in asking:
                self.advance(i, exc=e)
            return
        share = (time.perf_counter() - t0) / len(asking)
        for i, reply in zip(asking, replies, strict=True):
            self.advance(i, Reply(reply, share))
