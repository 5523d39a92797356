"""Suite and task specifications loaded from declarative TOML files, validated on load.

A suite file holds a ``[suite]`` table (name, version, step budget, settle steps, trials), the
suite's ``[fixtures]`` (static furniture with a fixed table-frame pose ``[x, y, yaw]`` and optionally the initial joint
positions of its moving parts, ``joints = { bottom_drawer = 0.14 }``) and a list
of ``[[tasks]]``, each with an instruction, a goal (a list of predicates, all of which must hold)
and its ``objects``: movable instances with a catalogue ``kind`` and a placement, either a
table region (``x = [lo, hi]``, ``y = [lo, hi]``, optional ``yaw = [lo, hi]``) or ``on = "other"``
/ ``on = "fixture.region"``. A suite may declare report groups (``[suite] groups = ["Pick&Place",
...]``, then ``group = "..."`` on every task); reports pool its tasks by group, as RoboCasa's
table does. Every mistake is reported with the file, the task and the field.
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from gdbench.errors import SuiteFileError, UnknownNameError, choices_text, did_you_mean
from gdbench.paths import suites_dir
from gdbench.sim.objects import CATALOGUE, ObjectModel, build_model
from gdbench.suites.goals import Predicate, parse_predicate

_NAME = re.compile(r"^[a-z][a-z0-9_]*$")


@dataclass(frozen=True)
class Placement:
    """Where an object starts: a table region or on top of / inside another object's region."""

    x: tuple[float, float] = (0.0, 0.0)
    y: tuple[float, float] = (0.0, 0.0)
    yaw: tuple[float, float] = (0.0, 0.0)
    on: str | None = None  # "object" or "object.region"
    # kitchens: the part of the region the object's centre is drawn from, ((depth lo, hi), (across
    # lo, hi)) in metres: depth behind the region's front face (its -x side), across from its centre
    # line towards the fixture's left (+y); None (either or both): anywhere in the region that way
    area: tuple[tuple[float, float] | None, tuple[float, float] | None] | None = None


@dataclass(frozen=True)
class ObjectSpec:
    """One object instance of a task (``fixed_pose`` for fixtures, ``placement`` for movable objects)."""

    name: str
    kind: str
    placement: Placement | None = None
    fixed_pose: tuple[float, float, float] | None = None
    joints: tuple[tuple[str, float], ...] = ()  # a fixture's initial joint positions: (part, value)

    @property
    def fixture(self) -> bool:
        return self.fixed_pose is not None

    def model(self) -> ObjectModel:
        return build_model(self.kind)


@dataclass(frozen=True)
class TaskSpec:
    """One task: its objects, instruction, goal and budgets."""

    suite: str
    suite_version: str
    index: int
    name: str
    instruction: str
    objects: tuple[ObjectSpec, ...]
    goal: tuple[Predicate, ...]
    max_steps: int
    settle_steps: int
    trials: int
    group: str = ""  # the suite's report group this task belongs to ("" when the suite has none)
    family: str = "libero"  # "libero" (procedural robosuite scenes), "robocasa" (kitchens) or "metaworld"
    env: str = ""  # the external env this task wraps (Meta-World: "reach-v3")
    # a kitchen task: the concrete task of each of the suite's kitchen scenes (trials split evenly
    # between them, in order), and for a concrete one the scene it is set in
    scenes: tuple[TaskSpec, ...] = ()
    kitchen: Any = None  # gdbench.suites.kitchen.KitchenSetting of a concrete kitchen task
    # a kitchen task: each movable object's kinds; trial i uses kind i mod len(kinds) of each
    variants: tuple[tuple[str, tuple[str, ...]], ...] = ()

    def scene_of(self, trial: int) -> int:
        """The kitchen scene trial ``trial`` is set in (0 for a task with one scene)."""
        if not self.scenes or trial < 0:
            return 0
        return min(len(self.scenes) - 1, trial * len(self.scenes) // self.trials)

    def kinds_of(self, trial: int) -> dict[str, str]:
        """The kind each movable object of a kitchen task has in ``trial`` (its kinds in turn)."""
        return {name: kinds[max(trial, 0) % len(kinds)] for name, kinds in self.variants}

    def for_trial(self, trial: int) -> TaskSpec:
        """The concrete task of ``trial`` (itself, except for a kitchen task: its scene's, with the
        trial's object kinds)."""
        if not self.scenes:
            return self
        return self.for_kinds(self.scene_of(trial), self.kinds_of(trial))

    def for_kinds(self, scene: int, kinds: dict[str, str]) -> TaskSpec:
        """The concrete task of kitchen ``scene`` with its movable objects of ``kinds`` (name ->
        kind) and the instruction naming them."""
        base = self.scenes[scene]
        objects = tuple(replace(o, kind=kinds.get(o.name, o.kind)) for o in base.objects)
        names = {o.name: o.kind.replace("_", " ") for o in objects if not o.fixture}
        return replace(base, objects=objects, instruction=self.instruction.format(**names))

    @property
    def env_id(self) -> str:
        return f"gdbench/{self.suite}-{self.name}-v0"

    def object(self, name: str) -> ObjectSpec:
        for o in self.objects:
            if o.name == name:
                return o
        raise UnknownNameError("object", name, [o.name for o in self.objects])


@dataclass(frozen=True)
class SuiteSpec:
    """A suite of tasks sharing a step budget and protocol."""

    name: str
    version: str
    description: str
    path: Path
    max_steps: int
    settle_steps: int
    trials: int
    tasks: tuple[TaskSpec, ...]
    groups: tuple[str, ...] = ()  # report groups in table order (RoboCasa: Pick&Place, Doors/Drawers, Others)
    family: str = "libero"

    def task(self, name: str) -> TaskSpec:
        for t in self.tasks:
            if t.name == name:
                return t
        raise UnknownNameError(f"task of suite {self.name!r}", name, self.task_names)

    @property
    def task_names(self) -> list[str]:
        return [t.name for t in self.tasks]


# ---------------------------------------------------------------- loading


def available_suites(directory: Path | None = None) -> list[str]:
    d = directory or suites_dir()
    return sorted(p.stem for p in d.glob("*.toml"))


def load_suite(name_or_path: str | Path, directory: Path | None = None) -> SuiteSpec:
    """Load a suite by name (``libero_spatial``) from the suites folder, or from a ``.toml`` path."""
    p = Path(name_or_path)
    if p.suffix == ".toml":
        path = p
        if not path.is_file():
            raise SuiteFileError(str(path), "no such suite file")
    else:
        d = directory or suites_dir()
        path = d / f"{name_or_path}.toml"
        if not path.is_file():
            raise UnknownNameError("suite", str(name_or_path), available_suites(d))
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise SuiteFileError(str(path), f"not valid TOML: {e}") from None
    return parse_suite(data, path)


class _Ctx:
    def __init__(self, path: Path) -> None:
        self.path = str(path)

    def err(self, message: str, task: str | None = None, field: str | None = None) -> SuiteFileError:
        return SuiteFileError(self.path, message, task, field)


def _get(ctx: _Ctx, table: dict[str, Any], key: str, typ: type | tuple[type, ...], where: str,
         task: str | None = None, default: Any = ...) -> Any:
    if key not in table:
        if default is ...:
            raise ctx.err("missing (required)", task, f"{where}{key}")
        return default
    value = table[key]
    if isinstance(value, bool) and typ in (int, float, (int, float)):
        raise ctx.err(f"expected a number, got {value!r}", task, f"{where}{key}")
    if not isinstance(value, typ):
        tname = typ.__name__ if isinstance(typ, type) else " or ".join(t.__name__ for t in typ)
        raise ctx.err(f"expected {tname}, got {value!r}", task, f"{where}{key}")
    return value


def _range(ctx: _Ctx, table: dict[str, Any], key: str, where: str, task: str,
           default: tuple[float, float] | None = None) -> tuple[float, float]:
    if key not in table:
        if default is None:
            raise ctx.err("missing (required for a table placement)", task, f"{where}{key}")
        return default
    v = table[key]
    if (not isinstance(v, list) or len(v) != 2 or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                          for x in v)):
        raise ctx.err(f"expected [low, high], got {v!r}", task, f"{where}{key}")
    lo, hi = float(v[0]), float(v[1])
    if lo > hi:
        raise ctx.err(f"empty region: low {lo} is above high {hi}", task, f"{where}{key}")
    return lo, hi


def _check_keys(ctx: _Ctx, table: dict[str, Any], allowed: set[str], where: str, task: str | None) -> None:
    for k in table:
        if k not in allowed:
            raise ctx.err(f"unknown key{did_you_mean(k, allowed)}; valid keys: {choices_text(allowed)}",
                          task, f"{where}{k}")


def _kind(ctx: _Ctx, value: Any, task: str | None, field: str) -> str:
    if not isinstance(value, str) or value not in CATALOGUE:
        raise ctx.err(
            f"unknown object kind {value!r}{did_you_mean(str(value), CATALOGUE)}; "
            f"valid kinds: {choices_text(CATALOGUE)}",
            task,
            field,
        )
    return value


def _fixtures(ctx: _Ctx, table: dict[str, Any], task: str | None, where: str) -> list[ObjectSpec]:
    out = []
    for name, spec in table.items():
        f = f"{where}{name}"
        if not isinstance(spec, dict):
            raise ctx.err("expected a table {kind = ..., pose = [x, y, yaw]}", task, f)
        _check_keys(ctx, spec, {"kind", "pose", "joints"}, f + ".", task)
        kind = _kind(ctx, spec.get("kind"), task, f + ".kind")
        if not build_model(kind).fixture:
            raise ctx.err(f"{kind!r} is a movable object, not a fixture; put it under objects", task, f + ".kind")
        pose = spec.get("pose")
        if not isinstance(pose, list) or len(pose) != 3 or not all(isinstance(x, (int, float)) for x in pose):
            raise ctx.err(f"expected pose = [x, y, yaw], got {pose!r}", task, f + ".pose")
        joints = _joints(ctx, spec.get("joints", {}), kind, task, f + ".joints")
        out.append(ObjectSpec(name, kind, fixed_pose=(float(pose[0]), float(pose[1]), float(pose[2])), joints=joints))
    return out


def _joints(ctx: _Ctx, table: Any, kind: str, task: str | None, field: str) -> tuple[tuple[str, float], ...]:
    """``joints = { part = value }``: initial joint positions of a fixture's moving parts, within their limits."""
    if not isinstance(table, dict):
        raise ctx.err(f"expected a table {{part = joint position}}, got {table!r}", task, field)
    parts = {p.name: p for p in build_model(kind).parts}
    out = []
    for part, value in table.items():
        if part not in parts:
            raise ctx.err(f"{kind!r} has no moving part {part!r}{did_you_mean(part, parts)}; "
                          f"its parts: {choices_text(parts) or 'none'}", task, f"{field}.{part}")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ctx.err(f"expected a joint position (number), got {value!r}", task, f"{field}.{part}")
        lo, hi = parts[part].limits
        if not lo <= value <= hi:
            raise ctx.err(f"{value} is outside the joint range [{lo:g}, {hi:g}] of {part!r}", task, f"{field}.{part}")
        out.append((part, float(value)))
    return tuple(out)


def parse_suite(data: dict[str, Any], path: Path) -> SuiteSpec:
    """Validate a parsed suite file and build its :class:`SuiteSpec`."""
    ctx = _Ctx(path)
    suite = _get(ctx, data, "suite", dict, "")
    _check_keys(ctx, suite, {"name", "version", "description", "max_steps", "settle_steps", "trials", "groups",
                             "family"}, "suite.", None)
    name = _get(ctx, suite, "name", str, "suite.")
    if not _NAME.match(name):
        raise ctx.err(f"suite name {name!r} must be lower_snake_case", None, "suite.name")
    version = str(_get(ctx, suite, "version", (str, int), "suite."))
    description = _get(ctx, suite, "description", str, "suite.", default="")
    max_steps = _get(ctx, suite, "max_steps", int, "suite.")
    settle = _get(ctx, suite, "settle_steps", int, "suite.", default=10)
    trials = _get(ctx, suite, "trials", int, "suite.", default=50)
    groups = _get(ctx, suite, "groups", list, "suite.", default=[])
    if not all(isinstance(g, str) and g for g in groups) or len(set(groups)) != len(groups):
        raise ctx.err(f"expected a list of distinct group names, got {groups!r}", None, "suite.groups")
    for key, v in (("max_steps", max_steps), ("trials", trials)):
        if v <= 0:
            raise ctx.err(f"must be positive, got {v}", None, f"suite.{key}")
    if settle < 0:
        raise ctx.err(f"must be zero or positive, got {settle}", None, "suite.settle_steps")
    family = _get(ctx, suite, "family", str, "suite.", default="libero")
    if family not in FAMILIES:
        raise ctx.err(f"unknown family {family!r}{did_you_mean(family, FAMILIES)}; valid: {', '.join(FAMILIES)}",
                      None, "suite.family")
    if family == "metaworld":
        return _parse_metaworld(ctx, data, path, name, version, description, max_steps, settle, trials, groups)
    if family == "robocasa":
        from gdbench.suites.kitchen import parse_kitchen_suite

        return parse_kitchen_suite(ctx, data, path, name, version, description, max_steps, settle, trials, groups)
    _check_keys(ctx, data, {"suite", "fixtures", "tasks"}, "", None)
    fixtures = _fixtures(ctx, _get(ctx, data, "fixtures", dict, "", default={}), None, "fixtures.")
    raw_tasks = _get(ctx, data, "tasks", list, "")
    if not raw_tasks:
        raise ctx.err("a suite needs at least one [[tasks]] entry", None, "tasks")
    tasks: list[TaskSpec] = []
    seen: set[str] = set()
    for i, t in enumerate(raw_tasks):
        tname, instruction = _task_head(ctx, t, i, seen, {"goal", "objects", "fixtures"})
        task_fixtures = {f.name: f for f in fixtures}
        for f in _fixtures(ctx, _get(ctx, t, "fixtures", dict, "", tname, default={}), tname, "fixtures."):
            task_fixtures[f.name] = f
        objects = _objects(ctx, _get(ctx, t, "objects", dict, "", tname), tname, task_fixtures)
        everything = {o.name: o for o in [*task_fixtures.values(), *objects]}
        goal_raw = _get(ctx, t, "goal", list, "", tname)
        if not goal_raw:
            raise ctx.err("a goal needs at least one predicate", tname, "goal")
        goal = []
        for j, g in enumerate(goal_raw):
            field = f"goal[{j}]"
            p = _predicate(ctx, g, tname, field, "On(a, b)")
            for obj in (p.subject,) if p.is_joint else (p.subject, p.target):
                if obj not in everything:
                    raise ctx.err(f"unknown object {obj!r}{did_you_mean(obj, everything)} in goal {g!r}; "
                                  f"objects of this task: {choices_text(everything)}", tname, field)
            if p.is_joint:
                model = everything[p.subject].model()
                parts = [q.name for q in model.parts]
                if p.region not in parts:
                    raise ctx.err(f"{p.subject!r} ({everything[p.subject].kind}) has no moving part {p.region!r}"
                                  f"{did_you_mean(p.region, parts)}; its parts: {choices_text(parts) or 'none'}",
                                  tname, field)
                goal.append(p)
                continue
            regions = everything[p.target].model().goal_region_names(p.name)
            if p.region not in regions:
                raise ctx.err(f"{p.target!r} ({everything[p.target].kind}) has no region {p.region!r}"
                              f"{did_you_mean(p.region, regions)}; its regions: {choices_text(regions) or 'none'}",
                              tname, field)
            if everything[p.subject].fixture:
                raise ctx.err(f"the subject {p.subject!r} of {g!r} is a fixture; it cannot move", tname, field)
            goal.append(p)
        tmax = _get(ctx, t, "max_steps", int, "", tname, default=max_steps)
        group = _get(ctx, t, "group", str, "", tname, default="")
        if groups and group not in groups:
            raise ctx.err(f"{'missing' if not group else f'unknown group {group!r}'}{did_you_mean(group, groups)}: "
                          f"every task needs one of the suite's groups: {', '.join(groups)}", tname, "group")
        if group and not groups:
            raise ctx.err(f"group {group!r}, but the suite declares no groups (suite.groups = [...])", tname, "group")
        tasks.append(TaskSpec(name, version, i, tname, instruction, (*task_fixtures.values(), *objects),
                              tuple(goal), tmax, settle, trials, group))
    return SuiteSpec(name, version, description, path, max_steps, settle, trials, tuple(tasks), tuple(groups))


FAMILIES = ("libero", "robocasa", "metaworld")
# RoboCasa's task names are CamelCase (PnPCounterToCab); gdbench's own are lower_snake_case
_CAMEL = re.compile(r"^[A-Z][A-Za-z0-9]*$")


def _predicate(ctx: _Ctx, g: Any, task: str, field: str, example: str) -> Predicate:
    """One goal entry parsed (a string; a mistake is reported with the task and field)."""
    if not isinstance(g, str):
        raise ctx.err(f"expected a predicate string like {example!r}, got {g!r}", task, field)
    try:
        return parse_predicate(g)
    except ValueError as e:
        raise ctx.err(str(e), task, field) from None


def _task_head(ctx: _Ctx, t: Any, i: int, seen: set[str], keys: set[str], camel: bool = False) -> tuple[str, str]:
    """A task table's name (lower_snake_case, unique in the suite) and instruction; ``keys`` are the
    family's own keys besides name, instruction, max_steps and group."""
    label = t.get("name") if isinstance(t, dict) and isinstance(t.get("name"), str) else f"#{i}"
    if not isinstance(t, dict):
        raise ctx.err("expected a table", label, "tasks")
    _check_keys(ctx, t, {"name", "instruction", "max_steps", "group", *keys}, "", label)
    tname = _get(ctx, t, "name", str, "", label)
    if camel:
        if not _CAMEL.match(tname):
            raise ctx.err(f"task name {tname!r} must be CamelCase like RoboCasa's (PnPCounterToCab)", label, "name")
    elif not _NAME.match(tname):
        raise ctx.err(f"task name {tname!r} must be lower_snake_case", label, "name")
    if tname in seen:
        raise ctx.err("duplicate task name (each task of a suite needs its own name)", tname, "name")
    seen.add(tname)
    instruction = _get(ctx, t, "instruction", str, "", tname)
    if not instruction.strip():
        raise ctx.err("empty instruction", tname, "instruction")
    return tname, instruction


def _parse_metaworld(ctx: _Ctx, data: dict[str, Any], path: Path, name: str, version: str, description: str,
                     max_steps: int, settle: int, trials: int, groups: list[str]) -> SuiteSpec:
    """A Meta-World suite: tasks name a Meta-World env (``env = "reach-v3"``) and an instruction."""
    from gdbench.suites.metaworld import env_names

    _check_keys(ctx, data, {"suite", "tasks"}, "", None)
    known = env_names()
    tasks: list[TaskSpec] = []
    seen: set[str] = set()
    for i, t in enumerate(_get(ctx, data, "tasks", list, "")):
        tname, instruction = _task_head(ctx, t, i, seen, {"env"})
        env = _get(ctx, t, "env", str, "", tname)
        if env not in known:
            raise ctx.err(f"unknown Meta-World env {env!r}{did_you_mean(env, known)}; valid: {choices_text(known, 8)}",
                          tname, "env")
        group = _get(ctx, t, "group", str, "", tname, default="")
        if (groups and group not in groups) or (group and not groups):
            raise ctx.err(f"group {group!r} is not one of the suite's groups {groups}", tname, "group")
        tmax = _get(ctx, t, "max_steps", int, "", tname, default=max_steps)
        tasks.append(TaskSpec(name, version, i, tname, instruction, (), (), tmax, settle, trials, group,
                              "metaworld", env))
    if not tasks:
        raise ctx.err("a suite needs at least one [[tasks]] entry", None, "tasks")
    return SuiteSpec(name, version, description, path, max_steps, settle, trials, tuple(tasks), tuple(groups),
                     "metaworld")


def _objects(ctx: _Ctx, table: dict[str, Any], task: str, fixtures: dict[str, ObjectSpec]) -> list[ObjectSpec]:
    if not table:
        raise ctx.err("a task needs at least one object", task, "objects")
    out: list[ObjectSpec] = []
    known = dict(fixtures)
    for name, spec in table.items():
        f = f"objects.{name}"
        if not _NAME.match(name):
            raise ctx.err(f"object name {name!r} must be lower_snake_case", task, f)
        if name in known:
            raise ctx.err("duplicate object name (already a fixture or object of this task)", task, f)
        if not isinstance(spec, dict):
            raise ctx.err("expected a table {kind = ..., x = [..], y = [..]} or {kind = ..., on = ...}", task, f)
        _check_keys(ctx, spec, {"kind", "x", "y", "yaw", "on"}, f + ".", task)
        kind = _kind(ctx, spec.get("kind"), task, f + ".kind")
        if build_model(kind).fixture:
            raise ctx.err(f"{kind!r} is a fixture; declare it under fixtures with a pose", task, f + ".kind")
        yaw = _range(ctx, spec, "yaw", f + ".", task, default=(0.0, 0.0))
        if "on" in spec:
            on = spec["on"]
            if not isinstance(on, str):
                raise ctx.err(f"expected 'object' or 'object.region', got {on!r}", task, f + ".on")
            base, _, region = on.partition(".")
            region = region or "top"
            if base not in known:
                raise ctx.err(f"unknown object {base!r}{did_you_mean(base, known)}: 'on' must name a fixture or an "
                              f"object declared before this one ({choices_text(known) or 'none yet'})", task, f + ".on")
            regions = known[base].model().regions
            if region not in regions:
                raise ctx.err(f"{base!r} has no region {region!r}; its regions: {choices_text(regions) or 'none'}",
                              task, f + ".on")
            for k in ("x", "y"):
                if k in spec:
                    raise ctx.err("give either 'on' or x/y ranges, not both", task, f + "." + k)
            placement = Placement(yaw=yaw, on=f"{base}.{region}")
        else:
            placement = Placement(x=_range(ctx, spec, "x", f + ".", task), y=_range(ctx, spec, "y", f + ".", task),
                                  yaw=yaw)
        o = ObjectSpec(name, kind, placement=placement)
        out.append(o)
        known[name] = o
    return out
