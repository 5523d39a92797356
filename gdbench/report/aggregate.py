"""Success counts of stored episodes: per (policy, suite, task) and pooled per (policy, suite).

Episodes with an ``error`` count as failures in the rates and are also counted separately. If the
same (policy, suite, task, trial) appears in several runs, the most recent run's episode is used
(by ``run.json`` ``created``, else the run directory's mtime) and a note says so. Runs of one label
that evaluated different policies are never pooled: they arrive with row labels of their own
(:func:`gdbench.report.load.row_labels`), and a note per label says which runs each row holds.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from gdbench.errors import count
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
    # a row label told apart from others of its run label -> the note saying which runs each of them holds
    label_notes: dict[str, str] = field(default_factory=dict)
    # a row label of checkpoints trained here -> the note saying how (trainer, budget, wall time, device)
    trained_notes: dict[str, str] = field(default_factory=dict)

    def notes_for(self, policies: list[str]) -> list[str]:
        """The label notes and trained-here notes of a table showing ``policies`` (each once)."""
        return list(dict.fromkeys([*(self.label_notes[p] for p in policies if p in self.label_notes),
                                   *(self.trained_notes[p] for p in policies if p in self.trained_notes)]))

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
        f"{count(n, 'episode')} of policy '{policy}' also {'appears' if n == 1 else 'appear'} in run {old}; used "
        f"the most recent run {new}"
        for (policy, new, old), n in sorted(overridden.items())
    ]
    label_notes = _label_notes(episodes)
    notes += list(dict.fromkeys(label_notes.values()))

    versions: dict[str, set[str]] = defaultdict(set)
    groups: dict[tuple[str, str, str], list[EpisodeResult]] = defaultdict(list)
    for (policy, suite, task, _trial), ep in sorted(chosen.items()):
        groups[(policy, suite, task)].append(ep.result)
        versions[suite].add(ep.result.suite_version)
    for suite, vs in sorted(versions.items()):
        if len(vs) > 1:
            notes.append(f"suite '{suite}' mixes versions {', '.join(sorted(vs))}; results are pooled")

    trained: dict[str, list[str]] = defaultdict(list)  # row label -> how each of its checkpoints was trained
    for ep in episodes:
        if ep.trained and ep.trained not in trained[ep.policy]:
            trained[ep.policy].append(ep.trained)
    agg = Aggregates(notes=notes, label_notes=label_notes,
                     trained_notes={p: f"{p}: " + "; ".join(ts) for p, ts in trained.items() if ts})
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


def _label_notes(episodes: list[RunEpisode], shown: int = 6) -> dict[str, str]:
    """For each run label whose runs have rows of their own (different policies under one label): each
    of those row labels -> one note naming the run directories of every such row."""
    rows: dict[str, dict[str, list[str]]] = defaultdict(dict)  # run label -> row label -> run dirs
    for ep in episodes:
        if ep.run_label:
            dirs = rows[ep.run_label].setdefault(ep.policy, [])
            if str(ep.run_dir) not in dirs:
                dirs.append(str(ep.run_dir))
    out: dict[str, str] = {}
    for label, by_row in sorted(rows.items()):
        parts = []
        for row, dirs in sorted(by_row.items()):
            listed = ", ".join(dirs[:shown]) + (f", ... ({len(dirs)} in all)" if len(dirs) > shown else "")
            parts.append(f"'{row}' from {'run' if len(dirs) == 1 else 'runs'} {listed}")
        note = (f"runs labelled '{label}' evaluated different policies, so each has a row of its own: "
                + "; ".join(parts) + " (name runs apart with gdbench run --label)")
        out.update(dict.fromkeys(by_row, note))
    return out
