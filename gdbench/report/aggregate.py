"""Success counts of stored episodes: per (policy, suite, task) and pooled per (policy, suite).

Episodes with an ``error`` count as failures in the rates and are also counted separately. If the
same (policy, suite, task, trial) appears in several runs, the most recent run's episode is used
(by ``run.json`` ``created``, else the run directory's mtime) and a note says so.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from gdbench.protocol.results import EpisodeResult
from gdbench.report.benchmarks import suite_order
from gdbench.report.stats import wilson_interval

if TYPE_CHECKING:
    from gdbench.report.load import RunEpisode


@dataclass(frozen=True)
class Stats:
    """Success counts of a group of episodes."""

    successes: int
    trials: int
    errors: int

    @property
    def rate(self) -> float:
        """Success fraction (0.0 when there are no trials)."""
        return self.successes / self.trials if self.trials else 0.0

    @property
    def ci(self) -> tuple[float, float]:
        """Wilson 95 % interval of the success fraction."""
        return wilson_interval(self.successes, self.trials)


def pooled(stats: list[Stats]) -> Stats:
    """The counts of several groups together."""
    return Stats(sum(s.successes for s in stats), sum(s.trials for s in stats), sum(s.errors for s in stats))


@dataclass(frozen=True)
class TaskRow:
    """Stats of one (policy, suite, task)."""

    policy: str
    suite: str
    task: str
    stats: Stats


@dataclass
class Aggregates:
    """Per-task and per-suite stats, with notes about how the data were combined."""

    per_task: list[TaskRow] = field(default_factory=list)
    per_suite: dict[tuple[str, str], Stats] = field(default_factory=dict)  # (policy, suite) -> pooled
    policies: list[str] = field(default_factory=list)
    suites: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def has_average(self) -> bool:
        """Tables of several suites end with an Average column."""
        return len(self.suites) > 1

    def average(self, policy: str) -> float | None:
        """Mean of the policy's per-suite rates, as the paper's Table 1 averages its four suites;
        None unless the policy has results on every suite of the table (a partial mean would not
        be comparable)."""
        stats = [self.per_suite.get((policy, s)) for s in self.suites]
        if any(st is None for st in stats):
            return None
        return sum(st.rate for st in stats if st is not None) / len(stats)


def aggregate(episodes: list[RunEpisode]) -> Aggregates:
    """Group episodes into per-(policy, suite, task) and pooled per-(policy, suite) stats.

    When a (policy, suite, task, trial) occurs in several runs the most recent run's episode wins.
    """
    chosen: dict[tuple[str, str, str, int], RunEpisode] = {}
    for ep in episodes:
        key = (ep.policy, *ep.result.key)
        prev = chosen.get(key)
        if prev is None or (ep.created, ep.run_id) > (prev.created, prev.run_id):
            chosen[key] = ep

    # Notes about overridden episodes: (policy, kept run, dropped run) -> count.
    overridden: dict[tuple[str, str, str], int] = defaultdict(int)
    for ep in episodes:
        win = chosen[(ep.policy, *ep.result.key)]
        if win is not ep and win.run_id != ep.run_id:
            overridden[(ep.policy, win.run_id, ep.run_id)] += 1
    notes = [
        f"{n} episode(s) of policy '{policy}' also appear in run {old}; used the most recent run {new}"
        for (policy, new, old), n in sorted(overridden.items())
    ]

    versions: dict[str, set[str]] = defaultdict(set)
    groups: dict[tuple[str, str, str], list[EpisodeResult]] = defaultdict(list)
    for (policy, suite, task, _trial), ep in sorted(chosen.items()):
        groups[(policy, suite, task)].append(ep.result)
        versions[suite].add(ep.result.suite_version)
    for suite, vs in sorted(versions.items()):
        if len(vs) > 1:
            notes.append(f"suite '{suite}' mixes versions {', '.join(sorted(vs))}; results are pooled")

    agg = Aggregates(notes=notes)
    by_suite: dict[tuple[str, str], list[Stats]] = defaultdict(list)
    for (policy, suite, task), results in sorted(groups.items()):
        stats = Stats(
            successes=sum(1 for r in results if r.success and r.error is None),
            trials=len(results),
            errors=sum(1 for r in results if r.error is not None),
        )
        agg.per_task.append(TaskRow(policy, suite, task, stats))
        by_suite[(policy, suite)].append(stats)
    agg.per_suite = {key: pooled(parts) for key, parts in sorted(by_suite.items())}
    agg.policies = sorted({p for p, _ in agg.per_suite})
    agg.suites = sorted({s for _, s in agg.per_suite}, key=suite_order)
    return agg
