"""Ablation specs (``ablations/*.toml``) and the grid the paper prints from their runs.

A spec names its switches and its variants; each variant is a policy card (a server per
checkpoint, a local checkpoint, any policy) with parameter overrides and the switches it has on::

    [ablation]
    name = "gaussiandream_libero"
    suites = ["libero_spatial", "libero_object", "libero_goal", "libero_long"]
    switches = ["Current Reconstruction", "Future Prediction", "Rendering Branch", "Depth Branch"]
    reference = "gaussiandream_libero_ablation"   # optional: results/reference/<name>.csv
    seeds = [0, 1]                                # optional: train and evaluate every variant per seed

    [[variants]]
    name = "A"
    policy = "gaussiandream"
    args = { port = 8001 }
    on = ["Current Reconstruction"]
    train = "A"          # optional: what ``gdbench ablate --train`` trains (see TRAIN_KINDS)

A variant may also set any run setting of :class:`gdbench.protocol.request.EvalRequest` that is not
the spec's to decide (:meth:`~gdbench.protocol.request.EvalRequest.variant_settings`), with the
setting's own name: ``perturb = ["camera=medium"]`` makes perturbation axes grid dimensions
(``ablations/robustness.toml``), ``latency_ms = 100`` and ``execution = "async"`` latency ones
(``ablations/latency.toml``), ``batch``, ``video``, ... The caller names the settings that exist
(``settings=``; this layer does not import the runner) and ``gdbench ablate`` checks their values with
the request itself before any variant runs.

``gdbench ablate`` runs (or resumes) the protocol of each variant on each suite into the run
``ablate-<name>-<variant>-<suite>`` (labelled ``<name>:<variant>``); with ``seeds`` each variant x
seed is trained (``--train``) and evaluated into ``ablate-<name>-<variant>-s<seed>-<suite>``
(labelled ``<name>:<variant>:s<seed>``, the seed also the evaluation's policy seed). :func:`grid`
gathers those runs per variant and suite: the mean over seeds with a hierarchical bootstrap interval,
a paired test of each variant against the base on the same trials (Holm across the variants), the
minimum detectable effect, and the published averages when the spec names reference numbers;
:func:`gdbench.report.layouts.grid_table` lays them out as the paper prints the grid, bold only where
a variant is significantly better than the base. :func:`trained_runs` gathers the provenance of the
natively trained checkpoints (recorded in each run's ``run.json`` by ``gdbench ablate``).
"""

from __future__ import annotations

import hashlib
import tomllib
import zlib
from collections import defaultdict
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from gdbench.errors import AblationSpecError, ReportError, choices_text, did_you_mean
from gdbench.report.aggregate import Stats
from gdbench.report.load import RunEpisode, load_reference
from gdbench.report.stats import (
    hierarchical_bootstrap_mean,
    holm,
    minimum_detectable_effect,
    sign_flip_exact,
)

# what ``gdbench ablate --train`` trains (gdbench.models.gaussiandream.train's variants): base = the policy
# without Z (the paper's pi0.5 row), z = Z tokens without an auxiliary loss, A-D = the paper's partial
# objectives, full = the whole objective, blind = state and language only (the floor)
NATIVE_TRAIN_KINDS = ("base", "z", "A", "B", "C", "D", "full", "blind")
# LeRobot baselines trained by lerobot-train (gdbench.policies.lerobot_train.RECIPES), evaluated through the
# lerobot card
LEROBOT_TRAIN_KINDS = ("lerobot:act", "lerobot:diffusion")
TRAIN_KINDS = (*NATIVE_TRAIN_KINDS, *LEROBOT_TRAIN_KINDS)
ALPHA = 0.05  # two-sided family-wise level of the paired tests (Holm)
POWER = 0.8  # the power the minimum detectable effect is computed for
AVERAGE = "Average"  # the scope of the mean over every suite (the grid's Average row)
VARIANT_KEYS = ("name", "policy", "args", "on", "seed", "train")  # a variant's own; its run settings besides
HEAD_KEYS = ("name", "description", "suites", "switches", "trials", "tasks", "reference", "seeds", "baselines")


@dataclass(frozen=True)
class Variant:
    name: str
    policy: str
    args: dict[str, Any] = field(default_factory=dict)
    on: tuple[str, ...] = ()
    seed: int = 0
    train: str = ""  # what --train trains (one of TRAIN_KINDS); "" derives it from ``on`` (none on: the base)
    # the run settings of its runs by EvalRequest's names (perturb, latency_ms, execution, batch, ...), as written
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def perturb(self) -> tuple[str, ...]:
        """The "axis=level" perturbations of every trial of the variant's runs (the ``perturb`` setting)."""
        return tuple(self.settings.get("perturb") or ())


@dataclass(frozen=True)
class AblationSpec:
    name: str
    description: str
    suites: tuple[str, ...]
    switches: tuple[str, ...]
    variants: tuple[Variant, ...]
    trials: int | None = None
    tasks: tuple[str, ...] = ()
    reference: str = ""
    path: str = ""
    seeds: tuple[int, ...] = ()  # training (and evaluation) seeds; () one run per variant, as before seeds
    baselines: tuple[str, ...] = ()  # variants the others are tested against: the best of them (see grid)

    def run_seeds(self) -> tuple[int | None, ...]:
        """The seeds each variant runs with: the spec's, or ``(None,)`` (one run, the variant's own seed)."""
        return self.seeds or (None,)

    def _seed(self, seed: int | None) -> int | None:
        return seed if seed is not None or not self.seeds else self.seeds[0]

    def run_id(self, variant: str, suite: str, seed: int | None = None) -> str:
        """The run of a variant (and seed) on a suite; a spec with seeds and no seed given: the first seed's."""
        s = self._seed(seed)
        return f"ablate-{self.name}-{variant}-{suite}" if s is None else f"ablate-{self.name}-{variant}-s{s}-{suite}"

    def run_ids(self) -> list[str]:
        """Every run of the spec: each variant x seed x suite."""
        return [self.run_id(v.name, s, seed) for v in self.variants for seed in self.run_seeds() for s in self.suites]

    def label(self, variant: str, seed: int | None = None) -> str:
        """The policy name of a variant's runs in tables (with seeds: one per seed)."""
        s = self._seed(seed)
        return f"{self.name}:{variant}" if s is None else f"{self.name}:{variant}:s{s}"

    @property
    def base(self) -> Variant | None:
        """The variant the others are tested against: the first whose ``train`` is ``base``, else the one
        named ``base``; None when there is none (the grid then has no tests and marks nothing)."""
        return next((v for v in self.variants if v.train == "base"),
                    next((v for v in self.variants if v.name == "base"), None))


def load_spec(path: Path, settings: tuple[str, ...] = ()) -> AblationSpec:
    """Read and validate an ablation spec; every mistake names the file and field. ``settings``: the run
    settings a variant may set besides its own keys (``gdbench ablate`` passes
    :meth:`~gdbench.protocol.request.EvalRequest.variant_settings`); their values are the request's to check."""
    def err(msg: str, where: str) -> AblationSpecError:
        return AblationSpecError(f"{path}: field {where!r}: {msg}")

    if not path.is_file():
        raise AblationSpecError(f"no such ablation spec: {path}")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as e:
        raise AblationSpecError(f"{path}: not valid TOML: {e}") from None
    unknown = set(data) - {"ablation", "variants"}
    if unknown:
        raise err(f"unknown table(s) {sorted(unknown)}; valid: ablation, variants", min(unknown))
    head = data.get("ablation")
    if not isinstance(head, dict):
        raise AblationSpecError(f"{path}: missing [ablation] table (name, suites, switches)")
    for k in head:
        if k not in HEAD_KEYS:
            raise err(f"unknown key{did_you_mean(k, HEAD_KEYS)}; valid keys: {choices_text(HEAD_KEYS)}", f"ablation.{k}")
    name = head.get("name")
    if not isinstance(name, str) or not name.replace("_", "").isalnum():
        raise err(f"expected a lower_snake_case name, got {name!r}", "ablation.name")
    suites = head.get("suites")
    if not isinstance(suites, list) or not suites or not all(isinstance(s, str) for s in suites):
        raise err(f"expected a non-empty list of suite names, got {suites!r}", "ablation.suites")
    switches = head.get("switches")
    if not isinstance(switches, list) or not switches or not all(isinstance(s, str) for s in switches):
        raise err(f"expected a non-empty list of switch names, got {switches!r}", "ablation.switches")
    trials = head.get("trials")
    if trials is not None and (not isinstance(trials, int) or trials <= 0):
        raise err(f"expected a positive integer, got {trials!r}", "ablation.trials")
    tasks = head.get("tasks", [])
    if not isinstance(tasks, list) or not all(isinstance(t, str) for t in tasks):
        raise err(f"expected a list of task names, got {tasks!r}", "ablation.tasks")
    seeds = head.get("seeds", [])
    if (not isinstance(seeds, list) or not seeds and "seeds" in head
            or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds)):
        raise err(f"expected a non-empty list of non-negative integers ([0, 1, 2]), got {seeds!r}", "ablation.seeds")
    if len(set(seeds)) < len(seeds):
        twice = sorted({s for s in seeds if seeds.count(s) > 1})
        raise err(f"seeds must be distinct, got {seeds!r} ({', '.join(map(str, twice))} more than once)",
                  "ablation.seeds")
    raw = data.get("variants")
    if not isinstance(raw, list) or not raw:
        raise AblationSpecError(f"{path}: needs at least one [[variants]] entry (name, policy, on)")
    variants, seen = [], set()
    for i, v in enumerate(raw):
        where = f"variants[{i}]"
        if not isinstance(v, dict):
            raise err("expected a table", where)
        valid = (*VARIANT_KEYS, *settings)
        for k in v:
            if k not in valid:
                raise err(f"unknown key{did_you_mean(k, valid)}; valid keys: {choices_text(valid)}", f"{where}.{k}")
        vname, policy = v.get("name"), v.get("policy")
        if not isinstance(vname, str) or not vname or not vname.replace("_", "").replace("-", "").isalnum():
            raise err(f"expected a short name (letters, digits, - and _), got {vname!r}", f"{where}.name")
        if vname in seen:
            raise err(f"duplicate variant name {vname!r}", f"{where}.name")
        seen.add(vname)
        if not isinstance(policy, str) or not policy:
            raise err(f"expected a policy card name or path, got {policy!r}", f"{where}.policy")
        args = v.get("args", {})
        if not isinstance(args, dict):
            raise err(f"expected a table of card parameters, got {args!r}", f"{where}.args")
        on = v.get("on", [])
        if not isinstance(on, list):
            raise err(f"expected a list of switch names, got {on!r}", f"{where}.on")
        for sw in on:
            if sw not in switches:
                raise err(f"unknown switch {sw!r}{did_you_mean(str(sw), switches)}; switches: {', '.join(switches)}",
                          f"{where}.on")
        train = v.get("train", "")
        if "train" in v and (not isinstance(train, str) or train not in TRAIN_KINDS):
            shown = f"{train!r}{did_you_mean(train, TRAIN_KINDS) if isinstance(train, str) else ''}"
            raise err(f"unknown training variant {shown}; valid: {', '.join(TRAIN_KINDS)} (base: no Z; z: Z without "
                      f"an auxiliary loss; A-D: the paper's partial objectives; full; blind: state and language only; "
                      f"lerobot:act, lerobot:diffusion: LeRobot's ACT and Diffusion Policy by lerobot-train)",
                      f"{where}.train")
        seed = v.get("seed", 0)
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise err(f"expected a non-negative integer, got {seed!r}", f"{where}.seed")
        if seeds and "seed" in v:
            raise err(f"the spec's ablation.seeds {seeds} give every run its seed; drop this variant's seed",
                      f"{where}.seed")
        run_settings = {k: v[k] for k in settings if k in v}
        if not isinstance(run_settings.get("perturb", []), list):
            raise err(f"expected a list of AXIS=LEVEL perturbations (\"camera=medium\"), got {v['perturb']!r}",
                      f"{where}.perturb")
        variants.append(Variant(vname, policy, dict(args), tuple(on), seed, train, run_settings))
    baselines = head.get("baselines", [])
    names = [v.name for v in variants]
    if (not isinstance(baselines, list) or "baselines" in head and not baselines
            or not all(isinstance(b, str) for b in baselines)):
        raise err(f"expected a non-empty list of variant names, got {baselines!r}", "ablation.baselines")
    for b in baselines:
        if b not in names:
            raise err(f"unknown variant {b!r}{did_you_mean(b, names)}; variants: {', '.join(names)}",
                      "ablation.baselines")
    return AblationSpec(name, str(head.get("description", "")), tuple(suites), tuple(switches), tuple(variants),
                        trials, tuple(tasks), str(head.get("reference", "")), str(path), tuple(seeds),
                        tuple(baselines))


# ----------------------------------------------------------------------------- the grid

Scene = tuple[str, str, int]  # (suite, task, trial): the same frozen scene in every run of the suite


@dataclass(frozen=True)
class Outcome:
    success: bool  # an episode that ended in an error is a failure (and counted apart)
    error: bool
    init_state_hash: str


@dataclass(frozen=True)
class SeedCell:
    """A variant on one scope (a suite, or :data:`AVERAGE`: every suite), over its seeds."""

    seeds: tuple[int | None, ...]  # the seeds with results on every task of the scope
    trials: int  # episodes over those seeds (per seed: ``trials / len(seeds)`` when they ran alike)
    mean: float  # the mean over seeds of each seed's rate (the mean of its suites' means of task rates)
    interval: tuple[float, float]  # hierarchical bootstrap 95% (one seed: the stratified trial bootstrap)
    seed_rates: tuple[float, ...]  # each seed's rate, in the order of ``seeds``


@dataclass(frozen=True)
class PairedTest:
    """A variant against the base on the scenes both evaluated in every seed (see :func:`paired_test`)."""

    variant: str
    scope: str  # a suite, or AVERAGE (the scenes of every suite)
    pairs: int  # scenes paired
    seeds_variant: int
    seeds_base: int
    base_rate: float  # on the paired scenes, over the base's seeds
    variant_rate: float
    p_value: float  # exact two-sided sign-flip test of the per-scene differences
    p_holm: float  # Holm's adjustment across the variants tested on this scope
    mde: float | None  # minimum detectable increase over base_rate (None: not even 100% would be)
    unpaired: int  # scenes some seed of either side lacks (left out)

    @property
    def difference(self) -> float:
        return self.variant_rate - self.base_rate

    @property
    def significant(self) -> bool:
        return self.p_holm < ALPHA

    @property
    def better(self) -> bool:
        """Significantly better than the base after Holm: the only cells the grid marks."""
        return self.significant and self.difference > 0


@dataclass
class Grid:
    """The measured results of an ablation's variants on its suites, the paired tests against its base,
    and published averages."""

    spec: AblationSpec
    rates: dict[tuple[str, str], Stats]  # (variant, suite) -> pooled stats over every seed
    reported: dict[str, float] = field(default_factory=dict)  # variant -> published average (fraction)
    cells: dict[tuple[str, str], SeedCell] = field(default_factory=dict)  # (variant, suite or AVERAGE)
    tests: dict[tuple[str, str], PairedTest] = field(default_factory=dict)  # (variant, suite or AVERAGE)
    base: str | None = None  # the variant tested against (None: no tests)
    notes: list[str] = field(default_factory=list)

    @property
    def seeded(self) -> bool:
        return bool(self.spec.seeds)

    def average(self, variant: str) -> float | None:
        """Mean of the variant's suite rates; None unless it has results on every suite."""
        cell = self.cells.get((variant, AVERAGE))
        if cell is not None:
            return cell.mean
        stats = [self.rates.get((variant, s)) for s in self.spec.suites]
        if any(s is None for s in stats):
            return None
        return sum(s.rate for s in stats if s is not None) / len(stats)


def collect_outcomes(spec: AblationSpec, episodes: list[RunEpisode]) -> dict[tuple[str, int | None], dict[Scene, Outcome]]:
    """Each variant x seed's outcome per scene, from episodes of runs labelled as the spec labels them
    (``<name>:<variant>`` or ``<name>:<variant>:s<seed>``); a scene in several runs: the latest run's."""
    labels = {spec.label(v.name, s): (v.name, s) for v in spec.variants for s in spec.run_seeds()}
    chosen: dict[tuple[str, int | None], dict[Scene, RunEpisode]] = defaultdict(dict)
    for ep in episodes:
        key = labels.get(ep.run_label or ep.policy)
        if key is None or ep.result.suite not in spec.suites:
            continue
        prev = chosen[key].get(ep.result.key)
        if prev is None or (ep.created, ep.run_id) > (prev.created, prev.run_id):
            chosen[key][ep.result.key] = ep
    return {key: {scene: Outcome(bool(e.result.success and e.result.error is None), e.result.error is not None,
                                 e.result.init_state_hash) for scene, e in scenes.items()}
            for key, scenes in chosen.items()}


def _stats(outcomes: list[Outcome]) -> Stats:
    return Stats(sum(o.success for o in outcomes), len(outcomes), sum(o.error for o in outcomes))


def _strata(scenes: dict[Scene, Outcome], suites: tuple[str, ...]) -> dict[tuple[str, str], tuple[int, int]]:
    """Per (suite, task) of ``suites``: (successes, trials)."""
    out: dict[tuple[str, str], list[int]] = {}
    for (suite, task, _), o in scenes.items():
        if suite in suites:
            c = out.setdefault((suite, task), [0, 0])
            c[0] += o.success
            c[1] += 1
    return {k: (c[0], c[1]) for k, c in out.items()}


def seed_cell(per_seed: dict[int | None, dict[Scene, Outcome]], suites: tuple[str, ...], boot_seed: int,
              n_boot: int = 2000) -> tuple[SeedCell | None, list[int | None]]:
    """The cell of one variant over ``suites`` (one suite, or all for the Average) and the seeds left out.

    A seed's rate is the mean over the suites of each suite's mean task rate (the paper averages suites;
    a suite's tasks count alike). A seed enters only with results on every task any seed has there (a
    seed still running a task it has not begun would bias the mean); its tasks may hold fewer trials."""
    strata = {s: _strata(scenes, suites) for s, scenes in per_seed.items()}
    union = sorted({k for st in strata.values() for k in st})
    if not union or not all(any(k[0] == s for k in union) for s in suites):
        return None, []
    used = [s for s in per_seed if set(strata[s]) == set(union)]
    left = [s for s in per_seed if s not in used and strata[s]]
    if not used:
        return None, left
    tasks_in = {s: sum(1 for k in union if k[0] == s) for s in suites}
    weights = [1.0 / (len(suites) * tasks_in[k[0]]) for k in union]
    counts = [[strata[s][k] for k in union] for s in used]
    rates = tuple(sum(w * c[0] / c[1] for w, c in zip(weights, row, strict=True)) for row in counts)
    interval = hierarchical_bootstrap_mean(counts, weights, n_boot=n_boot, seed=boot_seed)
    trials = sum(c[1] for row in counts for c in row)
    return SeedCell(tuple(used), trials, sum(rates) / len(rates), interval, rates), left


def paired_test(variant: str, scope: str, base: dict[int | None, dict[Scene, Outcome]],
                other: dict[int | None, dict[Scene, Outcome]], suites: tuple[str, ...]) -> PairedTest | None:
    """The variant against the base on the scenes of ``suites`` that every seed of both evaluated.

    Trial *i* of a task is the same frozen scene in every run, so scenes pair across the two sides. The
    seeds do not: seed 0 of the base and seed 0 of a variant are unrelated training runs (other models
    draw other numbers from the same generator), so pairing them would be arbitrary. Each scene's
    difference is therefore taken between the two sides' success fractions over their seeds,
    ``d = mean_variant - mean_base`` (held as the integer ``d * S_base * S_variant``), which uses every
    seed, does not depend on how the seeds are numbered and allows unequal seed counts. The test is the
    exact two-sided sign-flip test of these differences (:func:`gdbench.report.stats.sign_flip_exact`:
    under the null hypothesis the two sides are exchangeable on each scene); with one seed each it is
    the exact McNemar test. It asks whether these checkpoints differ on these scenes: it conditions
    on the trained checkpoints, so the spread between training seeds is what the cells' hierarchical
    intervals show, not what this test measures (with two seeds a ranking of seeds cannot reach
    p < 0.05). The minimum detectable effect is for the paired scenes x seeds of each side at the base
    rate (:func:`gdbench.report.stats.minimum_detectable_effect`). None when no scene pairs."""
    sides = [*base.values(), *other.values()]
    scope_scenes = [{k for k in s if k[0] in suites} for s in sides]
    if not base or not other:
        return None
    common = set.intersection(*scope_scenes)
    union = set.union(*scope_scenes)
    if not common:
        return None
    for scene in sorted(common):
        hashes = {s[scene].init_state_hash for s in sides if s[scene].init_state_hash}
        if len(hashes) > 1:
            suite, task, trial = scene
            raise ReportError(f"variant {variant!r} and the base started {suite}/{task} trial {trial} from different "
                              f"init states: their runs evaluated different suite versions, so they are not paired")
    nb, nv = len(base), len(other)
    diffs, sb, sv = [], 0, 0
    for scene in sorted(common):
        b = sum(s[scene].success for s in base.values())
        v = sum(s[scene].success for s in other.values())
        diffs.append(v * nb - b * nv)
        sb, sv = sb + b, sv + v
    n = len(common)
    base_rate, variant_rate = sb / (n * nb), sv / (n * nv)
    return PairedTest(variant, scope, n, nv, nb, base_rate, variant_rate, sign_flip_exact(diffs), 1.0,
                      minimum_detectable_effect(n * nb, n * nv, base_rate, ALPHA, POWER), len(union - common))


def grid(spec: AblationSpec, episodes: list[RunEpisode], reference_dir: Path | None, n_boot: int = 2000) -> Grid:
    """The grid from the episodes of the spec's runs (labels ``<spec>:<variant>[:s<seed>]``) and optional
    published averages (``<reference_dir>/<spec.reference>.csv``: a ``variant`` and an ``average``
    column, in percent).

    Per variant and suite (and over every suite, the Average): the pooled counts, and the mean over
    seeds with its hierarchical bootstrap interval (:func:`seed_cell`; each cell's bootstrap seeded with
    the CRC-32 of ``<spec>/<variant>/<scope>``, so the grid is the same on every machine); per variant
    other than the base and per scope the paired test (:func:`paired_test`), Holm-adjusted across the
    variants of that scope."""
    outcomes = collect_outcomes(spec, episodes)
    by_variant: dict[str, dict[int | None, dict[Scene, Outcome]]] = defaultdict(dict)
    for (vname, seed), scenes in outcomes.items():
        by_variant[vname][seed] = scenes
    g = Grid(spec, {}, base=spec.base.name if spec.base is not None else None)
    scopes = [*((s, (s,)) for s in spec.suites), *([(AVERAGE, spec.suites)] if len(spec.suites) > 1 else [])]
    for v in spec.variants:
        seeds = dict(sorted(by_variant.get(v.name, {}).items(), key=lambda kv: -1 if kv[0] is None else kv[0]))
        for s in spec.suites:
            parts = [o for scenes in seeds.values() for k, o in scenes.items() if k[0] == s]
            if parts:
                g.rates[(v.name, s)] = _stats(parts)
        for scope, suites in scopes:
            cell, left = seed_cell(seeds, suites, zlib.crc32(f"{spec.name}/{v.name}/{scope}".encode()), n_boot)
            if cell is not None:
                g.cells[(v.name, scope)] = cell
            if left:
                g.notes.append(f"{v.name} on {scope}: seed(s) {', '.join(map(str, left))} left out of the mean "
                               f"(no results on some of the tasks the other seeds ran)")
    if spec.baselines:
        g.base = best_baseline(g, spec.baselines, scopes[-1][0])
    if g.base is not None:
        for scope, suites in scopes:
            found = [t for v in spec.variants if v.name != g.base
                     and (t := paired_test(v.name, scope, by_variant.get(g.base, {}), by_variant.get(v.name, {}),
                                           suites)) is not None]
            for t, p in zip(found, holm([t.p_value for t in found]), strict=True):
                g.tests[(t.variant, scope)] = replace(t, p_holm=p)
    if spec.reference and reference_dir is not None:
        refs = load_reference(reference_dir / f"{spec.reference}.csv", key="variant", columns=("average",))
        g.reported = {r.method: r.values["average"] for r in refs if "average" in r.values}
    return g


def best_baseline(g: Grid, baselines: tuple[str, ...], scope: str) -> str | None:
    """The spec's baseline with the highest measured mean on ``scope`` (the Average over the suites,
    or the one suite): the variant the others are tested against, named in the grid's notes. Chosen
    after measuring, the strongest of the baselines: a variant significantly above it is above each."""
    measured = [(g.cells[(b, scope)].mean, -i, b) for i, b in enumerate(baselines) if (b, scope) in g.cells]
    if not measured:
        return None
    best = max(measured)[2]
    others = ", ".join(f"{b} {g.cells[(b, scope)].mean * 100:.1f}%" for b in baselines if (b, scope) in g.cells)
    g.notes.append(f"tested against the best baseline: {best} (highest mean on {scope} of {others})")
    return best


# ----------------------------------------------------------------------------- provenance of trained variants

NATIVE_CARD = "gaussiandream-native"
LEROBOT_CARD = "lerobot"
# the cards whose runs evaluate a checkpoint trained here, and the parameter naming it
TRAINED_CARDS = {NATIVE_CARD: "checkpoint", LEROBOT_CARD: "path"}


def trained_checkpoint(meta: dict[str, Any]) -> tuple[str, str] | None:
    """The (card, checkpoint path) a run of a trained card evaluated (None for any other run)."""
    cfg = meta.get("config", {})
    card = Path(str(cfg.get("policy_card", ""))).stem
    ckpt = (cfg.get("policy_params") or {}).get(TRAINED_CARDS.get(card, ""))
    return (card, str(ckpt)) if card in TRAINED_CARDS and ckpt else None


@dataclass(frozen=True)
class TrainedRun:
    """One variant x seed trained here (natively, or by lerobot-train): its checkpoint and what trained it
    (the provenance dict of ``gdbench.models.gaussiandream.provenance`` or of
    ``gdbench.policies.lerobot_train``: ``checkpoint``, ``checkpoint_sha256``, ``code_commit``,
    ``data``, ``final_losses``, ``history``, ...; values may be ``"unknown"``; ``{}`` when none was recorded)."""

    variant: str
    seed: int | None
    checkpoint: str
    provenance: dict[str, Any]
    changed: bool = False  # the checkpoint on disk is no longer the one the run evaluated (other hash)

    def get(self, key: str) -> Any:
        return self.provenance.get(key, "unknown")

    @property
    def label(self) -> str:
        return self.variant if self.seed is None else f"{self.variant} s{self.seed}"


def data_digest(data: Any) -> str:
    """One short hash of the demo files a checkpoint trained on (each file's sha256, in file order):
    variants trained on the same demos share it, whether or not they read the sidecars (the base reads
    none); ``unknown`` when the data were not recorded."""
    if not isinstance(data, list) or not data:
        return "unknown"
    text = "\n".join(str(d.get("sha256", "?")) for d in data if isinstance(d, dict))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def run_metas(run_dirs: list[Path]) -> list[tuple[Path, dict[str, Any]]]:
    """Each run's directory and its ``run.json`` as stored (read only)."""
    from gdbench.errors import StoreError
    from gdbench.protocol.store import RunStore

    out = []
    for d in run_dirs:
        try:
            out.append((d, RunStore.open(d, repair=False).meta))
        except StoreError as exc:
            raise ReportError(str(exc)) from exc
    return out


def trained_runs(spec: AblationSpec, runs: list[tuple[Path, dict[str, Any]]],
                 given: dict[str, dict[str, Any]] | None = None) -> list[TrainedRun]:
    """The trained variant x seeds among ``runs`` (each run's directory and its ``run.json``): runs of the
    ``gaussiandream-native`` card with a ``checkpoint`` parameter or of the ``lerobot`` card with a ``path``
    (:data:`TRAINED_CARDS`), one entry per checkpoint
    (its suites share it), in the spec's variant and seed order.

    The provenance is the one recorded in ``run.json`` (``provenance``: what was evaluated), else the
    one ``given`` for its checkpoint path (read from the checkpoint now), else ``{}``. ``run.json``
    holds no loss history (it would dwarf the run's record): that comes from ``given`` when the
    checkpoint there is still the one evaluated (the same hash); when it is not, the entry says so
    (``changed``)."""
    labels = {spec.label(v.name, s): (v.name, s) for v in spec.variants for s in spec.run_seeds()}
    order = {key: i for i, key in enumerate(labels.values())}
    found: dict[tuple[str, int | None], TrainedRun] = {}
    for _, meta in runs:
        trained = trained_checkpoint(meta)
        key = labels.get(str(meta.get("config", {}).get("policy", "")))
        if key is None or trained is None:
            continue
        ckpt = trained[1]
        recorded, fresh = meta.get("provenance") or {}, (given or {}).get(str(ckpt)) or {}
        prov, changed = dict(recorded or fresh), False
        if recorded and fresh:
            if fresh.get("checkpoint_sha256") == recorded.get("checkpoint_sha256"):
                prov.setdefault("history", fresh.get("history"))
            else:
                changed = True
        prev = found.get(key)
        if prev is None or (not prev.provenance and prov):
            found[key] = TrainedRun(key[0], key[1], str(ckpt), prov, changed)
    return [found[k] for k in sorted(found, key=lambda k: order[k])]
