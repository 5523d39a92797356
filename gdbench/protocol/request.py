"""The one declaration of a run's settings: :class:`EvalRequest`.

``gdbench.evaluate(request)`` (or its keywords), :func:`gdbench.api.prepare_run` and the options
of ``gdbench run`` (names, help, parsing of ``KEY=VALUE`` and ``I/N`` forms) are all derived from
the fields below. A new setting is one field here with its :func:`setting` metadata; the CLI
option appears by itself, and :func:`gdbench.api.prepare_run` reads it from the request.

A request checks what it can alone (positive counts, modes, the forms of perturbations and of a
latency model, what a resume may change) when it is made, so a mistake is a
:class:`~gdbench.errors.GdbenchError` naming the setting before anything is built. What needs the
suite, the policy or the store (unknown names, trials beyond the frozen ones) is checked by
:func:`gdbench.api.prepare_run`.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from gdbench.errors import GdbenchError, SettingError, UnknownNameError
from gdbench.protocol.config import RECORD_MODES, VIDEO_MODES, parse_shard
from gdbench.protocol.latency import EXECUTIONS, FORMS, parse_latency

EXECUTORS = ("pool", "ray")
SERVER_PARAMS = ("host", "port")  # the policy parameters a resume may change: where a policy server lives
RESUME_KEEPS = ("suite", "tasks", "trials", "batch", "shard", "label")  # a resumed run's own, never given again
# what an ablation spec's variant may not set: the spec and ``gdbench ablate`` decide the suite, the trials and
# the run (variants name their policy, parameters and seed with their own keys: policy, args, seed)
NOT_PER_VARIANT = ("suite", "tasks", "trials", "policy", "policy_args", "policy_seed", "workers", "out", "resume",
                   "executor", "ray_address", "shard", "until_decided", "stopping", "run_id", "label")
STOPPING = {"alpha": float, "beta": float, "effect": float, "max_trials": int, "block": int}


def setting(default: Any = None, *, help: str, flag: str | None = None, factory: Callable[[], Any] | None = None,
            cli: Mapping[str, Any] | None = None, from_cli: Callable[[Any], Any] | None = None,
            python_only: bool = False) -> Any:
    """A field of :class:`EvalRequest` with what its ``gdbench run`` option needs: ``flag`` (default
    ``--<name>``), ``help``, ``cli`` (click.option's other keywords: type, multiple, metavar, callback,
    ...), ``from_cli`` (the option's value to the field's); ``python_only``: no option."""
    meta = {"help": help, "flag": flag, "cli": dict(cli or {}), "from_cli": from_cli, "python_only": python_only}
    if factory is not None:
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)


def _policy_args(items: Any) -> dict[str, Any]:
    from gdbench.policies.registry import parse_policy_args

    return parse_policy_args(tuple(items)) if items else {}


def _shard(text: Any) -> tuple[int, int] | None:
    if not text:
        return None
    try:
        return parse_shard(str(text))
    except ValueError as e:
        raise SettingError("shard", str(e)) from None


def parse_stopping(items: Any) -> dict[str, Any]:
    """``--stopping KEY=VALUE`` items as :func:`gdbench.api.until_decided`'s keyword arguments."""
    out: dict[str, Any] = {}
    for item in items or ():
        key, sep, value = str(item).partition("=")
        if not sep or key not in STOPPING:
            raise SettingError("stopping", f"{item!r}: expected KEY=VALUE with KEY one of {', '.join(STOPPING)}")
        try:
            out[{"max_trials": "max_pairs", "block": "block_trials"}.get(key, key)] = STOPPING[key](value)
        except ValueError:
            raise SettingError("stopping", f"{item!r}: {key} must be a number") from None
    return out


def _perturb_help() -> str:
    from gdbench.suites.perturbations import AXES

    return ("Perturb every trial (repeatable, one level per axis: --perturb camera=medium --perturb sensor=noise); "
            "trial i perturbed is paired with clean trial i. Axes and levels: "
            + "; ".join(f"{a.name}={'|'.join(a.levels)}" for a in AXES.values()) + " (a resumed run keeps its own).")


def _positive_option(ctx: Any, param: Any, value: int | None) -> int | None:
    if value is not None and value <= 0:
        import click

        raise click.BadParameter(f"must be a positive integer, got {value}")
    return value


POSITIVE = {"type": int, "callback": _positive_option}


@dataclass(frozen=True)
class EvalRequest:
    """Everything a user decides about one evaluation (see the module docstring)."""

    suite: str | None = setting(help="Suite to evaluate (see `gdbench list suites`).")
    policy: str = setting("scripted", help="Policy card name or path to a card .toml (see `gdbench list policies`).",
                          cli={"show_default": True})
    tasks: tuple[str, ...] = setting(factory=tuple, flag="--task", help="Only these tasks (repeatable; default: all).",
                                     cli={"multiple": True}, from_cli=tuple)
    trials: int | None = setting(help="Trials per task (default: the suite's, 50).", cli=POSITIVE)
    policy_args: dict[str, Any] = setting(factory=dict, flag="--policy-arg", help="Override a card parameter (with "
                                          "--resume: only host and port, where a policy server lives).",
                                          cli={"multiple": True, "metavar": "KEY=VALUE"}, from_cli=_policy_args)
    policy_seed: int = setting(0, help="Seed for stochastic policies.", cli={"type": int, "show_default": True})
    workers: int | None = setting(help="Worker processes (default: all cores).", cli=POSITIVE)
    out: str | os.PathLike[str] | None = setting(help="Results root (default: results/).",
                                                 cli={"type": "dir"})
    batch: int | None = setting(help="Episodes of a task each worker runs at once, their policy queries answered in "
                                "one batched call (policies with act_batch; default 1).", cli=POSITIVE)
    save_actions: bool | None = setting(flag="--save-actions/--no-save-actions", help="Keep each episode's actions "
                                        "in the run (actions/), for the replay policy (default: keep; a resumed run "
                                        "keeps its own choice).")
    video: str | None = setting(help="Write mp4s of the agent and wrist views with the instruction and outcome to "
                                "videos/<suite>/<task>/ (default: none; a resumed run keeps its own).",
                                cli={"choices": VIDEO_MODES})
    video_max: int | None = setting(help="At most this many videos per task, the lowest trials (default 5).",
                                    cli=POSITIVE)
    record: str | None = setting(help="'rerun': one .rrd per episode in recordings/<suite>/<task>/ (cameras, eef "
                                 "path, actions, chunks, subgoals, outcome; default: none).",
                                 cli={"choices": RECORD_MODES})
    resume: str | os.PathLike[str] | None = setting(help="Resume a run (its directory or run id under --out/runs/); "
                                                    "episodes that ended with an error are run again.")
    executor: str = setting("pool", help="pool: worker processes on this machine; ray: Ray actors on a cluster "
                            "(--workers of them).", cli={"choices": EXECUTORS, "show_default": True})
    ray_address: str | None = setting(help="With --executor ray: the cluster to join (default: a new local one).")
    shard: tuple[int, int] | None = setting(help="Run only slice I of N of the plan (1 <= I <= N), into a run of its "
                                            "own, for job arrays; `gdbench merge` joins the shards' runs.",
                                            cli={"metavar": "I/N"}, from_cli=_shard)
    perturb: tuple[str, ...] | None = setting(help="", cli={"multiple": True, "metavar": "AXIS=LEVEL"},
                                              from_cli=lambda v: list(v) if v else None)
    latency_ms: str | None = setting(help="Modelled inference latency of every query: " + FORMS + "; drawn per query "
                                     "from the trial's seed, so the same on every machine (default 0; a resumed run "
                                     "keeps its own).", cli={"metavar": "MODEL"})
    execution: str | None = setting(help="What the robot does while a query is in flight: sync (the world waits: "
                                    "today's protocol), hold (it holds still, then runs the new chunk), async (it "
                                    "runs the rest of the previous chunk; the new chunk's actions whose time has "
                                    "passed are dropped); default sync.", cli={"choices": EXECUTIONS})
    until_decided: str | os.PathLike[str] | None = setting(
        help="Compare with RUN_A (a finished run of the same suite, tasks and trials) as it runs: trials in blocks, "
             "in trial order, each block's pairs fed to a sequential test; no new trials once decided (recorded in "
             "run.json; --resume without it completes the run).", cli={"metavar": "RUN_A"})
    stopping: dict[str, Any] = setting(factory=dict, help="With --until-decided: alpha (0.05), beta (0.2), effect "
                                       "(0.1: the minimum difference of success rates), max_trials (all), block "
                                       "(trials per task per block; default: enough for every worker).",
                                       cli={"multiple": True, "metavar": "KEY=VALUE"}, from_cli=parse_stopping)
    run_id: str | None = setting(help="Name of the new run (default: <time>-<suite>-<policy>-<random>).",
                                 cli={"hidden": True})
    label: str | None = setting(help="The run's row in tables (default: the card's name and what tells its runs "
                                "apart: its checkpoint, gaussiandream-native@full-2500, or its server, "
                                "remote@host:port; a resumed run keeps its own).")

    def __post_init__(self) -> None:
        norm = object.__setattr__
        norm(self, "tasks", tuple(self.tasks or ()))
        norm(self, "policy_args", dict(self.policy_args or {}))
        norm(self, "stopping", dict(self.stopping or {}))
        if self.perturb is not None:
            from gdbench.suites.perturbations import perturbation_set

            norm(self, "perturb", tuple(self.perturb))
            perturbation_set(self.perturb)  # AXIS=LEVEL checked before anything else
        if self.latency_ms is not None:
            norm(self, "latency_ms", str(self.latency_ms))
            if not self.latency_ms.startswith("measured:"):  # a measured run's times are read by prepare_run
                parse_latency(self.latency_ms, self.execution)
        if self.execution is not None:
            parse_latency(None, self.execution)
        if self.executor not in EXECUTORS:
            raise UnknownNameError("executor", self.executor, EXECUTORS)
        for name, value, valid in (("video", self.video, VIDEO_MODES), ("record", self.record, RECORD_MODES)):
            if value is not None and value not in valid:
                raise UnknownNameError(f"{name} mode", value, valid)
        for name in ("trials", "workers", "batch", "video_max"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value <= 0):
                raise SettingError(name, f"{name} must be a positive integer, got {value!r}")
        if self.resume is not None:
            given = resume_conflicts(self)
            if given:
                raise GdbenchError(f"a resumed run continues with its own settings (and keeps its label); drop "
                                   f"{', '.join(given)}")
            other = sorted(set(self.policy_args) - set(SERVER_PARAMS))
            if other:
                raise SettingError("policy_args", f"a resumed run keeps its policy's settings; of its parameters only "
                                                  f"where its server lives may change ({', '.join(SERVER_PARAMS)}), "
                                                  f"not {', '.join(other)}")
        if self.stopping and self.until_decided is None:
            raise SettingError("stopping", "sets the rule of until_decided; give the run to compare with too")

    @classmethod
    def settings(cls) -> tuple[dataclasses.Field[Any], ...]:
        return dataclasses.fields(cls)

    @classmethod
    def variant_settings(cls) -> tuple[str, ...]:
        """The settings an ablation variant may set (``ablations/*.toml``: ``perturb = [...]``, ``latency_ms``,
        ``execution``, ``batch``, ...): every setting but those the spec and ``gdbench ablate`` decide."""
        return tuple(f.name for f in dataclasses.fields(cls) if f.name not in NOT_PER_VARIANT)

    @classmethod
    def of(cls, request: str | EvalRequest | None = None, policy: str | None = None, **settings: Any) -> EvalRequest:
        """A request from ``evaluate``'s arguments: a request as it is, or the settings as keywords (the suite
        and the policy also positionally; an unknown setting is a TypeError naming the valid ones)."""
        if isinstance(request, EvalRequest):
            if policy is not None or settings:
                raise TypeError("give an EvalRequest alone, or settings as keywords, not both")
            return request
        for name, value in (("suite", request), ("policy", policy)):
            if value is not None:
                if name in settings:
                    raise TypeError(f"{name} given twice (positionally and as a keyword)")
                settings[name] = value
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(settings) - names)
        if unknown:
            raise TypeError(f"unknown setting(s) {', '.join(unknown)}; valid: {', '.join(sorted(names))}")
        return cls(**settings)

    @classmethod
    def from_cli(cls, options: Mapping[str, Any]) -> EvalRequest:
        """A request from ``gdbench run``'s option values (each converted by its field's ``from_cli``)."""
        values: dict[str, Any] = {}
        for f in dataclasses.fields(cls):
            if f.metadata.get("python_only") or f.name not in options:
                continue
            value, convert = options[f.name], f.metadata.get("from_cli")
            values[f.name] = convert(value) if convert is not None else value
        return cls(**{k: v for k, v in values.items() if v is not None})


def resume_conflicts(request: Any) -> list[str]:
    """The settings given that a resumed run keeps as its own (a request, or the CLI's option values)."""
    get = request.get if isinstance(request, Mapping) else lambda k: getattr(request, k, None)
    return [name for name in RESUME_KEEPS if get(name)]


def flag_of(name: str) -> str:
    """The ``gdbench run`` option of a setting (``policy_args`` -> ``--policy-arg``)."""
    for f in dataclasses.fields(EvalRequest):
        if f.name == name:
            return (f.metadata.get("flag") or "--" + name.replace("_", "-")).split("/")[0]
    return "--" + name.replace("_", "-")


def cli_options(command: Callable[..., Any]) -> Callable[..., Any]:
    """Decorate ``command`` with one click option per setting of :class:`EvalRequest`, in field order."""
    import click

    for f in reversed(dataclasses.fields(EvalRequest)):
        if f.metadata.get("python_only"):
            continue
        kw = dict(f.metadata["cli"])
        if kw.get("type") == "dir":
            kw["type"] = click.Path(file_okay=False)
        if "choices" in kw:
            kw["type"] = click.Choice(kw.pop("choices"))
        if f.default is not dataclasses.MISSING and f.default is not None and "default" not in kw:
            kw["default"] = f.default
        help_text = f.metadata["help"] or (_perturb_help() if f.name == "perturb" else "")
        flag = f.metadata.get("flag") or "--" + f.name.replace("_", "-")
        if "/" in flag:
            kw.setdefault("default", None)
        command = click.option(flag, f.name, help=help_text, **kw)(command)
    return command
