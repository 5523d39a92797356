"""Which benchmark a suite's results belong to: the one place reports tell them apart.

gdbench runs three kinds of LIBERO-named suites, and their numbers must never be mistaken for
one another:

- the **official LIBERO benchmark** (``official_libero_spatial``, ``_object``, ``_goal``, ``_10``
  = LIBERO-Long, ``_90``): comparable with published LIBERO numbers;
- the **LIBERO-PRO** perturbations of it (``official_libero_<base>_<kind>``, base spatial / object /
  goal / 10, kind lan / object / swap / task);
- gdbench's own **procedural LIBERO-style scenes** (``libero_spatial``, ..., ``libero_long``) and
  **procedural RoboCasa-style kitchens** (``robocasa_h50``): not comparable with published numbers.

Every suite name reports know is in :data:`SUITES` (a :class:`SuiteInfo` naming its
:class:`Benchmark`); layouts ask :func:`suite_info` and never test a suite name themselves. A suite
not listed is an ordinary suite (its own tables, no published rows unless a reference file names it).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Benchmark:
    """A benchmark a suite's results belong to, as tables name it."""

    title: str  # what its tables say the numbers are
    comparable: bool  # published numbers of the benchmark may be printed beside measured ones
    note: str = ""  # said under every table of its suites ("" for nothing)
    original: str = ""  # a stand-in's original benchmark, whose published numbers are not comparable


OFFICIAL_LIBERO = Benchmark("Official LIBERO benchmark", comparable=True)
LIBERO_PRO = Benchmark("LIBERO-PRO (perturbed official LIBERO)", comparable=True)
PROCEDURAL_LIBERO = Benchmark(
    "gdbench's procedural LIBERO-style scenes", comparable=False, original="LIBERO",
    note="gdbench's own procedural LIBERO-style scenes (procedural objects on robosuite 1.5), not LIBERO's "
         "scenes: not comparable with published LIBERO numbers")
PROCEDURAL_ROBOCASA = Benchmark(
    "gdbench's procedural RoboCasa-style kitchens", comparable=False, original="RoboCasa",
    note="gdbench's own procedural RoboCasa-style kitchens (RoboCasa's own kitchen assets are not installable "
         "here): not comparable with published RoboCasa numbers")


@dataclass(frozen=True)
class SuiteInfo:
    """What reports know of a suite name."""

    name: str
    benchmark: Benchmark
    title: str  # its column in its benchmark's table ("Spatial"), or its full title
    reference_key: str = ""  # its column in the published numbers (results/reference/libero.csv)
    base: str = ""  # LIBERO-PRO: the base suite it perturbs (spatial, object, goal, 10)
    perturbation: str = ""  # LIBERO-PRO: lan, object, swap or task


# LIBERO's four Table 1 suites: (base as LIBERO-PRO names it, column title, published-numbers key).
LIBERO_COLUMNS = (("spatial", "Spatial", "libero_spatial"), ("object", "Object", "libero_object"),
                  ("goal", "Goal", "libero_goal"), ("10", "Long", "libero_long"))
PROCEDURAL_LIBERO_NAMES = {"spatial": "libero_spatial", "object": "libero_object", "goal": "libero_goal",
                           "10": "libero_long"}
# LIBERO-PRO's perturbation kinds (suite-name suffix -> column title) and what each changes.
PRO_KINDS = {"lan": "Language", "object": "Object", "swap": "Swap", "task": "Task"}
PRO_KIND_NOTE = ("perturbations (suite official_libero_<base>_<kind>): Language (lan) paraphrased instructions, "
                 "Object (object) changed object appearance, Swap (swap) objects in other positions, "
                 "Task (task) changed tasks")


def official_suite(base: str) -> str:
    """The official LIBERO suite of a base (``"10"`` -> ``official_libero_10``, LIBERO-Long)."""
    return f"official_libero_{base}"


def pro_suite(base: str, kind: str) -> str:
    """The LIBERO-PRO suite perturbing ``base`` by ``kind`` (``official_libero_object_lan``)."""
    return f"official_libero_{base}_{kind}"


def _catalogue() -> dict[str, SuiteInfo]:
    """Every suite name reports know, in table order: official LIBERO, LIBERO-90, procedural LIBERO,
    LIBERO-PRO (by base, then kind), the procedural kitchens."""
    out: list[SuiteInfo] = []
    out += [SuiteInfo(official_suite(b), OFFICIAL_LIBERO, t, ref, base=b) for b, t, ref in LIBERO_COLUMNS]
    out.append(SuiteInfo(official_suite("90"), OFFICIAL_LIBERO, "LIBERO-90", base="90"))
    out += [SuiteInfo(PROCEDURAL_LIBERO_NAMES[b], PROCEDURAL_LIBERO, t, base=b) for b, t, _ in LIBERO_COLUMNS]
    out += [SuiteInfo(pro_suite(b, k), LIBERO_PRO, f"{t} {kt}", base=b, perturbation=k)
            for b, t, _ in LIBERO_COLUMNS for k, kt in PRO_KINDS.items()]
    out.append(SuiteInfo("robocasa_h50", PROCEDURAL_ROBOCASA, "Human-50"))
    return {s.name: s for s in out}


SUITES: dict[str, SuiteInfo] = _catalogue()
ORDER = tuple(SUITES)


def suite_info(suite: str) -> SuiteInfo | None:
    """What reports know of ``suite`` (None: an ordinary suite)."""
    return SUITES.get(suite)


def suite_order(suite: str) -> tuple[int, str]:
    """Sort key of a suite: the known suites in :data:`SUITES` order, then the rest by name."""
    return (ORDER.index(suite) if suite in SUITES else len(ORDER), suite)


def table1_suites(benchmark: Benchmark) -> tuple[SuiteInfo, ...]:
    """The suites of ``benchmark`` in the paper's Table 1 columns, in its order (LIBERO-90 and the
    LIBERO-PRO suites are not among them)."""
    bases = [b for b, _, _ in LIBERO_COLUMNS]
    return tuple(s for s in SUITES.values() if s.benchmark is benchmark and s.base in bases and not s.perturbation)


@dataclass(frozen=True)
class Table1:
    """A table in the paper's Table 1 layout: its file stem, the benchmark whose suites fill it and
    the published numbers printed beside (a reference file stem; "" for none)."""

    name: str
    benchmark: Benchmark
    reference: str


# The official suites fill the paper's table, beside its reported rows; gdbench's procedural scenes
# have a table of their own, never beside published numbers.
TABLE1S = (Table1("libero", OFFICIAL_LIBERO, "libero"), Table1("libero_procedural", PROCEDURAL_LIBERO, ""))
PRO_TABLE = "libero_pro"  # the file stem of the LIBERO-PRO robustness table


def suite_title(suite: str) -> str:
    """A suite's name as a table heading: ``LIBERO-Spatial`` for the official one, ``libero_spatial
    (procedural LIBERO-style)`` for gdbench's, the name itself for any other."""
    info = suite_info(suite)
    if info is None:
        return suite
    if info.benchmark is OFFICIAL_LIBERO:
        return info.title if info.title.startswith("LIBERO") else f"LIBERO-{info.title}"
    if info.benchmark is LIBERO_PRO:
        return f"LIBERO-PRO {info.title}"
    return f"{suite} (procedural)"


def suite_notes(suites: list[str]) -> list[str]:
    """The notes the benchmarks of ``suites`` ask every table of them to carry (each once)."""
    notes = [info.benchmark.note for s in suites if (info := suite_info(s)) is not None and info.benchmark.note]
    return list(dict.fromkeys(notes))
