"""Typed records of one evaluation: the per-episode result and its JSON form."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

SCHEMA_VERSION = 1


@dataclass(frozen=True)
class EpisodeError:
    """An exception raised by the policy or the simulator during an episode (never a plain failure)."""

    type: str
    message: str
    where: str  # "policy" | "simulator" | "harness"
    traceback: str = ""


@dataclass(frozen=True)
class EpisodeResult:
    """Everything recorded about one episode; one JSON line in ``episodes.jsonl``."""

    suite: str
    suite_version: str
    task: str
    trial: int
    seed: int
    init_state_hash: str
    policy: str
    policy_seed: int
    success: bool
    steps: int
    subgoals: dict[str, bool] = field(default_factory=dict)  # truth of each predicate at the end
    subgoals_ever: dict[str, bool] = field(default_factory=dict)  # did it hold at any step
    wall_time_s: float = 0.0
    policy_time_s: float = 0.0  # the policy's reset and queries as the runner timed them (remote: round trips)
    policy_calls: int = 0
    # model time a policy server reported (server_timing.infer_ms), summed over the policy_server_calls
    # queries that reported it; None for in-process policies, servers that report none, older run files
    policy_server_time_s: float | None = None
    policy_server_calls: int = 0
    final_state_hash: str = ""
    error: EpisodeError | None = None
    instruction: str = ""  # the prompt the policy was given (LIBERO-PRO's _lan suites: the perturbed one)
    # the run's perturbations ("axis=level", canonical order; () for a clean episode and older run files) and
    # what each applied on this trial, keyed by "axis=level" (the env's scene axes and the runner's language
    # and sensor axes; JSON data)
    perturbations: tuple[str, ...] = ()
    perturbation_detail: dict[str, Any] = field(default_factory=dict)
    # each policy query's time as the runner measured it (a served policy's round trip), and the model times a
    # policy server reported, in ms (() in older run files)
    query_ms: tuple[float, ...] = ()
    query_server_ms: tuple[float, ...] = ()
    # a run with modelled latency (gdbench.protocol.latency): each query's latency (ms) and the control steps it
    # was in flight (() for a sync run)
    latency_ms: tuple[float, ...] = ()
    delay_steps: tuple[int, ...] = ()
    # the policy actions executed, in order (stored beside the record, never in the JSON line)
    actions: Any = field(default=None, compare=False, repr=False)

    @property
    def key(self) -> tuple[str, str, int]:
        """Identity of the episode inside a run: (suite, task, trial)."""
        return (self.suite, self.task, self.trial)

    def to_json(self) -> dict[str, Any]:
        d = dataclasses.asdict(dataclasses.replace(self, actions=None))
        del d["actions"]
        d["schema"] = SCHEMA_VERSION
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> EpisodeResult:
        d = dict(d)
        d.pop("schema", None)
        err = d.get("error")
        if err is not None:
            d["error"] = EpisodeError(**err)
        for key in ("perturbations", "query_ms", "query_server_ms", "latency_ms", "delay_steps"):
            if key in d:
                d[key] = tuple(d[key] or ())
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})
