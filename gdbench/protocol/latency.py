"""Modelled inference latency: the world keeps moving (or the robot holds) while the policy thinks.

A run's :class:`Latency` is a latency *model* and an *execution mode*. Time is modelled, never read
from a clock, so a run gives the same episodes on every machine, under any load and worker count:

- ``sync`` (the default): the world waits for every answer, latency ignored (every run before this
  setting existed).
- ``hold``: a query sent at step ``t`` is answered ``d = ceil(latency / control period)`` steps later;
  meanwhile the robot holds still (the robot's no-op with its gripper command kept), then it executes
  the new chunk from its first action.
- ``async``: meanwhile the robot executes the rest of the previous chunk (holding once that runs
  out); the answer was computed from the observation of step ``t``, so its first ``d`` actions, whose
  time has passed, are dropped and the next ``replan_every`` run.

At latency 0 every mode is ``sync``, step for step. Each query's latency is drawn from the model by a
generator seeded with the trial's scene seed, so every policy meets the same latencies on the same
trial (paired comparisons stay paired). Models (the text of ``--latency-ms``):

- ``180`` (or ``fixed:180``): every query takes 180 ms;
- ``lognormal:mean=180,p95=300``: a log-normal with that mean and 95th percentile (p95 > mean);
- ``uniform:low=100,high=300``;
- ``measured:RUN``: the round-trip times recorded by the queries of an earlier run (a served run's
  round trips, an in-process run's inference times), replayed by drawing from them; the samples are
  copied into this run's ``run.json``, so it never depends on the other run again.

What the policy is told (only when a query is in flight for at least one step): two extension keys
of the observation, ignored by policies (and openpi servers) that do not read them:
:data:`DELAY_KEY` (``d``, an int) and :data:`COMMITTED_KEY` (the ``(d, action_dim)`` actions the
robot will execute while the query is in flight: the committed prefix of real-time chunking).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gdbench.errors import SettingError, UnknownNameError
from gdbench.paths import EPISODES_FILE, RUN_FILE
from gdbench.seeding import derive_seed

EXECUTIONS = ("sync", "hold", "async")
MODELS = ("fixed", "lognormal", "uniform", "measured")
DELAY_KEY = "gdbench/delay_steps"  # steps the query is in flight (int)
COMMITTED_KEY = "gdbench/committed_actions"  # (delay_steps, action_dim) actions executed meanwhile
Z95 = 1.6448536269514722  # the standard normal's 95th percentile
FORMS = ("MS (a fixed latency), fixed:MS, lognormal:mean=MS,p95=MS, uniform:low=MS,high=MS, measured:RUN "
         "(the query times recorded in an earlier run)")


@dataclass(frozen=True)
class Latency:
    """A run's latency model and execution mode (see the module docstring)."""

    model: str = "0"  # the model's canonical text ("0", "180", "lognormal:mean=180,p95=300", "measured:<run>")
    execution: str = "sync"
    samples_ms: tuple[float, ...] = field(default=(), repr=False)  # measured: the recorded query times, sorted

    def __post_init__(self) -> None:
        if self.execution not in EXECUTIONS:
            raise UnknownNameError("execution mode", self.execution, EXECUTIONS)

    @property
    def active(self) -> bool:
        """Whether time passes during queries (a mode other than sync and a model other than 0 ms)."""
        return self.execution != "sync" and self.model not in ("0", "fixed:0")

    @property
    def model_text(self) -> str:
        """The model as tables print it: ``180 ms``, ``lognormal:mean=180,p95=300``, ``measured:<run id>``."""
        if self.model.startswith("measured:"):
            return "measured:" + Path(self.model.split(":", 1)[1]).name
        return f"{self.model} ms" if _number(self.model) is not None else self.model

    @property
    def label(self) -> str:
        """How tables name it: ``sync``, or ``hold 180 ms``."""
        return f"{self.execution} {self.model_text}" if self.active else "sync"

    def mean_ms(self) -> float:
        """The model's mean latency (what reports put on the x axis)."""
        kind, params = _parse(self.model)
        if kind == "fixed":
            return params["ms"]
        if kind == "lognormal":
            return params["mean"]
        if kind == "uniform":
            return (params["low"] + params["high"]) / 2
        return float(np.mean(self.samples_ms)) if self.samples_ms else 0.0

    def draws(self, scene_seed: int) -> Iterator[float]:
        """The latency (ms) of each query of the trial whose scene seed is ``scene_seed``, in order."""
        kind, params = _parse(self.model)
        rng = np.random.default_rng(derive_seed("latency", scene_seed))
        if kind == "lognormal":
            mu, sigma = lognormal_params(params["mean"], params["p95"])
        pool = np.asarray(self.samples_ms, dtype=np.float64)
        while True:
            if kind == "fixed":
                yield params["ms"]
            elif kind == "lognormal":
                yield float(rng.lognormal(mu, sigma))
            elif kind == "uniform":
                yield float(rng.uniform(params["low"], params["high"]))
            else:
                yield float(pool[rng.integers(len(pool))])

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {"model": self.model, "execution": self.execution}
        if self.samples_ms:
            d["samples_ms"] = list(self.samples_ms)
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any] | None) -> Latency:
        d = d or {}
        return cls(str(d.get("model", "0")), str(d.get("execution", "sync")),
                   tuple(float(x) for x in d.get("samples_ms") or ()))


def delay_steps(ms: float, control_hz: float) -> int:
    """The control steps a query of ``ms`` milliseconds is in flight: ``ceil(ms / period)``."""
    period = 1000.0 / control_hz
    return max(0, math.ceil(ms / period - 1e-9))


def lognormal_params(mean: float, p95: float) -> tuple[float, float]:
    """(mu, sigma) of the log-normal with this mean and 95th percentile.

    mean = exp(mu + sigma^2 / 2) and p95 = exp(mu + z sigma), so sigma^2 / 2 - z sigma + ln(p95 / mean) = 0;
    the smaller root is the one whose p95 lies above the mean."""
    r = math.log(p95 / mean)
    disc = Z95 * Z95 - 2 * r
    if r <= 0 or disc < 0:
        top = mean * math.exp(Z95 * Z95 / 2)
        raise SettingError("latency_ms", f"latency lognormal:mean={mean:g},p95={p95:g}: a log-normal's p95 lies above its "
                                         f"mean and below {top:.0f} ms (mean x e^(z^2/2))")
    sigma = Z95 - math.sqrt(disc)
    return math.log(mean) - sigma * sigma / 2, sigma


def _number(text: str) -> float | None:
    try:
        v = float(text)
    except ValueError:
        return None
    return v


def _parse(model: str) -> tuple[str, dict[str, float]]:
    """A canonical model's kind and parameters (see :func:`parse_latency` for the forms)."""
    if _number(model) is not None:
        return "fixed", {"ms": float(model)}
    kind, _, rest = model.partition(":")
    if kind == "fixed":
        return "fixed", {"ms": float(rest)}
    if kind == "measured":
        return "measured", {}
    return kind, {k: float(v) for k, v in (p.split("=", 1) for p in rest.split(","))}


def parse_latency(text: str | float | None, execution: str | None, *,
                  base: str | os.PathLike[str] | None = None) -> Latency:
    """The :class:`Latency` of ``--latency-ms TEXT --execution MODE`` (a :class:`SettingError` naming the valid
    forms for anything else). ``measured:RUN`` reads RUN's recorded query times (RUN a run folder, or a run id
    under ``base/runs``)."""
    mode = execution or "sync"
    if mode not in EXECUTIONS:
        raise SettingError("execution", f"execution mode {mode!r}: valid modes are {', '.join(EXECUTIONS)}")
    if text is None:
        text = "0"
    if isinstance(text, bool):
        raise SettingError("latency_ms", f"latency {text!r}: valid forms are {FORMS}")
    text = str(text).strip()
    value = _number(text)
    if value is not None:
        if not math.isfinite(value) or value < 0:
            raise SettingError("latency_ms", f"latency {text!r} ms: a latency is a finite number >= 0")
        return Latency(f"{value:g}", mode)
    kind, sep, rest = text.partition(":")
    if not sep or kind not in MODELS:
        raise SettingError("latency_ms", f"latency {text!r}: valid forms are {FORMS}")
    if kind == "fixed":
        return parse_latency(rest, mode)
    if kind == "measured":
        path, samples = measured_samples(rest, base)
        return Latency(f"measured:{path}", mode, samples)
    want = {"lognormal": ("mean", "p95"), "uniform": ("low", "high")}[kind]
    params: dict[str, float] = {}
    for part in filter(None, rest.split(",")):
        key, eq, val = part.partition("=")
        v = _number(val.strip()) if eq else None
        if key.strip() not in want or v is None or not math.isfinite(v) or v < 0:
            raise SettingError("latency_ms", f"latency {text!r}: {kind} takes {'=MS,'.join(want)}=MS "
                                             f"(milliseconds >= 0), got {part!r}")
        params[key.strip()] = v
    if set(params) != set(want):
        raise SettingError("latency_ms", f"latency {text!r}: {kind} needs {' and '.join(want)}")
    if kind == "lognormal":
        if params["mean"] <= 0:
            raise SettingError("latency_ms", f"latency {text!r}: a log-normal's mean is > 0")
        lognormal_params(params["mean"], params["p95"])
    elif params["high"] < params["low"]:
        raise SettingError("latency_ms", f"latency {text!r}: high is below low")
    canonical = f"{kind}:" + ",".join(f"{k}={params[k]:g}" for k in want)
    return Latency(canonical, mode)


def measured_samples(run: str, base: str | os.PathLike[str] | None = None) -> tuple[str, tuple[float, ...]]:
    """The folder of ``run`` and the query times (ms, sorted) its episodes recorded."""
    rdir = Path(run)
    if not (rdir / RUN_FILE).is_file() and base is not None and (Path(base) / "runs" / run / RUN_FILE).is_file():
        rdir = Path(base) / "runs" / run
    if not (rdir / RUN_FILE).is_file():
        raise SettingError("latency_ms", f"measured:{run}: no run there (a run folder, or a run id under "
                                         f"{Path(base or 'results') / 'runs'})")
    samples: list[float] = []
    path = rdir / EPISODES_FILE
    for line in path.read_text().splitlines() if path.is_file() else ():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        samples += [float(x) for x in rec.get("query_ms") or () if isinstance(x, (int, float))]
    if not samples:
        raise SettingError("latency_ms", f"measured:{run}: its episodes recorded no query times (a run made "
                                         f"before gdbench recorded them, or with no finished episode)")
    return str(rdir.resolve()), tuple(sorted(round(s, 3) for s in samples))


def percentiles(values: list[float] | tuple[float, ...]) -> dict[str, float]:
    """p50 / p95 / mean / count of query times (what run.json records of a run's queries)."""
    a = np.asarray(values, dtype=np.float64)
    if not len(a):
        return {"count": 0}
    return {"count": len(a), "mean": round(float(a.mean()), 3), "p50": round(float(np.percentile(a, 50)), 3),
            "p95": round(float(np.percentile(a, 95)), 3)}
