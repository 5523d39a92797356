"""The typed configuration of a run, as ``run.json`` stores it and every reader reads it back.

:class:`RunConfig` is written once when a run is created (``gdbench run``, :func:`gdbench.evaluate`)
and read by resume, replay and reports through :meth:`RunConfig.from_json`, never key by key. Its
JSON form is the ``config`` object of ``run.json`` (see ``results/README.md``); runs written before
a field existed read back with that field's default.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from gdbench.errors import StoreError
from gdbench.protocol.latency import Latency

VIDEO_MODES = ("none", "failures", "all")
RECORD_MODES = ("none", "rerun")


@dataclass(frozen=True)
class SuiteProtocol:
    """The suite's protocol when the run was made: trials per task, every task, report groups."""

    trials: int
    tasks: tuple[str, ...]
    groups: tuple[str, ...] = ()
    task_groups: dict[str, str] = field(default_factory=dict)  # task -> group (tasks with one)


@dataclass(frozen=True)
class Recording:
    """What the run records beside its results (never changing an outcome)."""

    video: str = "none"  # none | failures | all
    video_max: int = 5  # videos kept per task (the lowest trials)
    record: str = "none"  # none | rerun

    def __post_init__(self) -> None:
        if self.video not in VIDEO_MODES:
            raise ValueError(f"video must be one of {', '.join(VIDEO_MODES)}, got {self.video!r}")
        if self.record not in RECORD_MODES:
            raise ValueError(f"record must be one of {', '.join(RECORD_MODES)}, got {self.record!r}")
        if self.video_max <= 0:
            raise ValueError(f"video_max must be positive, got {self.video_max}")


def parse_shard(text: str) -> tuple[int, int]:
    """``"I/N"`` (1 <= I <= N) as ``(I, N)``; a ValueError naming the form otherwise."""
    head, sep, tail = text.partition("/")
    try:
        i, n = int(head), int(tail)
    except ValueError:
        i = n = 0
    if not sep or not 1 <= i <= n:
        raise ValueError(f"a shard is I/N with 1 <= I <= N (e.g. 2/8: the second of eight), got {text!r}")
    return i, n


def shard_of(plan: list[tuple[str, int]], shard: tuple[int, int] | None) -> list[tuple[str, int]]:
    """Slice ``I`` of ``N`` of a plan: contiguous (so a shard builds few tasks' envs), the slices
    disjoint and together the whole plan, the same on every machine."""
    if shard is None:
        return list(plan)
    i, n = shard
    return list(plan[(i - 1) * len(plan) // n: i * len(plan) // n])


@dataclass(frozen=True)
class RunConfig:
    """Everything that decides a run's episodes, and how they are labelled in tables."""

    suite: str
    suite_version: str
    tasks: tuple[str, ...]
    trials: int
    policy: str  # the label in tables (--label, else gdbench.protocol.labels.default_label; kept on resume)
    policy_card: str  # the card's name or path, to rebuild the policy on resume
    policy_adapter: str
    policy_params: dict[str, Any]
    policy_seed: int
    workers: int
    settle_steps: int
    max_steps: dict[str, int]
    batch: int
    observation: dict[str, Any]  # the policy's requirements and convention (Requirements.record())
    protocol: SuiteProtocol | None  # None in runs written before run.json recorded it
    recording: Recording = Recording()
    save_actions: bool = True  # each episode's actions kept in actions/ (a resume keeps the run's choice)
    # the files the run was configured from, with their content hashes (see gdbench.protocol.sources):
    # {"suite": {"path", "sha256"}, "init_states": {...}, "policy_card": {...}}; a resume refuses changed ones
    sources: dict[str, dict[str, str]] = field(default_factory=dict)
    shard: tuple[int, int] | None = None  # (I, N): this run holds slice I of N of the plan (see shard_of)
    # what the policy said of itself when the run was made (see gdbench.protocol.labels; "" / {} in runs written
    # before it was recorded): what it runs ("full-2500": a checkpoint's variant and step), and for a served
    # policy the server's {"url", "metadata"}
    policy_identity: str = ""
    policy_server: dict[str, Any] = field(default_factory=dict)
    # what the policy said of the weights it loaded ({} for none, and in runs written before it was recorded):
    # a LeRobot checkpoint's {"kind", "type", "weights_sha256", "folder", "versions", ...}
    policy_checkpoint: dict[str, Any] = field(default_factory=dict)
    # the perturbations of every episode ("axis=level" in canonical order, see gdbench.suites.perturbations);
    # () a clean run (and runs written before they existed); a resume keeps them
    perturbations: tuple[str, ...] = ()
    # the modelled inference latency and execution mode (gdbench.protocol.latency; sync in runs written before
    # it existed); a resume keeps it
    latency: Latency = field(default_factory=Latency)

    def __post_init__(self) -> None:
        if self.trials <= 0 or self.batch <= 0 or self.workers <= 0:
            raise ValueError(f"trials, batch and workers must be positive, got {self.trials}, {self.batch}, "
                             f"{self.workers}")
        if not self.tasks:
            raise ValueError("a run needs at least one task")
        if self.shard is not None and not (len(self.shard) == 2 and 1 <= self.shard[0] <= self.shard[1]):
            raise ValueError(f"shard must be (I, N) with 1 <= I <= N, got {self.shard}")

    def plan(self) -> list[tuple[str, int]]:
        """Every (task, trial) of the run's full plan, in the order shards slice it."""
        return [(t, i) for t in self.tasks for i in range(self.trials)]

    def planned(self) -> list[tuple[str, int]]:
        """The (task, trial) pairs this run holds: its shard's slice of the plan, or all of it."""
        return shard_of(self.plan(), self.shard)

    @property
    def replan_every(self) -> int:
        """The chunk length the policy was asked for (what a replay re-executes)."""
        return int(self.observation.get("replan_every", 5))

    def to_json(self) -> dict[str, Any]:
        """The ``config`` object of ``run.json``."""
        d = asdict(self)
        d["tasks"] = list(self.tasks)
        d["perturbations"] = list(self.perturbations)
        d["latency"] = self.latency.to_json()
        if self.protocol is not None:
            d["protocol"]["tasks"] = list(self.protocol.tasks)
            d["protocol"]["groups"] = list(self.protocol.groups)
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any], where: str = "run.json") -> RunConfig:
        """Read a stored ``config`` back (a malformed one is a :class:`StoreError` naming ``where``)."""
        try:
            p = d.get("protocol") or {}
            r = d.get("recording") or {}
            return cls(
                suite=str(d["suite"]), suite_version=str(d.get("suite_version", "")), tasks=tuple(d["tasks"]),
                trials=int(d["trials"]), policy=str(d.get("policy", d.get("policy_card", ""))),
                policy_card=str(d.get("policy_card", d.get("policy", ""))),
                policy_adapter=str(d.get("policy_adapter", "")), policy_params=dict(d.get("policy_params", {})),
                policy_seed=int(d.get("policy_seed", 0)), workers=int(d.get("workers", 1)),
                settle_steps=int(d.get("settle_steps", 10)), max_steps=dict(d.get("max_steps", {})),
                batch=int(d.get("batch", 1)), observation=dict(d.get("observation", {})),
                protocol=SuiteProtocol(int(p["trials"]), tuple(p["tasks"]), tuple(p.get("groups", ())),
                                       dict(p.get("task_groups", {}))) if p else None,
                recording=Recording(str(r.get("video", "none")), int(r.get("video_max", 5)),
                                    str(r.get("record", "none"))),
                save_actions=bool(d.get("save_actions", True)),
                sources={str(k): dict(v) for k, v in (d.get("sources") or {}).items()},
                shard=tuple(int(x) for x in d["shard"]) if d.get("shard") else None,  # type: ignore[arg-type]
                policy_identity=str(d.get("policy_identity") or ""),
                policy_server=dict(d.get("policy_server") or {}),
                policy_checkpoint=dict(d.get("policy_checkpoint") or {}),
                perturbations=tuple(str(k) for k in d.get("perturbations") or ()),
                latency=Latency.from_json(d.get("latency")),
            )
        except (KeyError, TypeError, ValueError) as e:
            raise StoreError(f"{where}: not a gdbench run configuration ({type(e).__name__}: {e})") from None
