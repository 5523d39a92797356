"""The one table model every report is laid out in and rendered from (:mod:`gdbench.report.render`).

A :class:`Table` is a label column (``corner`` heads it) and value columns; each :class:`Row` holds
one :class:`Cell` per value column. A cell is one of

- measured: ``stats`` (rate, trials, Wilson interval), with the trials the protocol asks for
  (``expected``) so a cell with fewer is marked;
- a derived mean of rates (``mean``), shown without interval or trials;
- a published number (``reported``);
- literal ``text`` (a count, a formatted difference, a label of a second label column);
- a difference of two rates in percentage points (``delta``), written signed;
- a switch ``mark`` (on/off: a check or a cross, written as each format writes it).

Layouts decide the content (which cell is the best of its column or row, where a section starts);
renderers decide only how it is written.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from gdbench.report.aggregate import Stats


def pct(x: float) -> str:
    """A fraction as a percentage with one decimal: ``0.984 -> "98.4"`` (every report's numbers)."""
    return f"{100.0 * x:.1f}"


def points(x: float) -> str:
    """A difference of fractions in signed percentage points: ``0.12 -> "+12.0"``."""
    return f"{100.0 * x:+.1f}"


@dataclass(frozen=True)
class Cell:
    """One table cell (see the module docstring for its kinds)."""

    stats: Stats | None = None
    mean: float | None = None  # a mean of rates where pooling would differ (shown without interval)
    reported: float | None = None  # a published rate (fraction)
    expected: int | None = None  # trials the protocol asks for
    text: str | None = None  # a literal cell
    mark: bool | None = None  # a switch: on (check) or off (cross)
    delta: float | None = None  # a difference of two rates (fraction), shown in signed points
    best: bool = False  # the best of its column (or row): bold where the format can

    @property
    def value(self) -> float | None:
        """The rate the cell shows (None for a missing, text or mark cell)."""
        if self.reported is not None:
            return self.reported
        if self.mean is not None:
            return self.mean
        return self.stats.rate if self.stats is not None and self.stats.trials else None

    @property
    def short(self) -> bool:
        """Fewer trials than the protocol asks for."""
        return self.stats is not None and self.expected is not None and self.stats.trials < self.expected


@dataclass
class Row:
    label: str
    cells: list[Cell]
    reported: bool = False  # a row of published numbers
    source: str = ""  # where the published numbers come from
    section: str | None = None  # a new section starts here: "" a rule only, else a rule and this heading


@dataclass
class Table:
    name: str  # file stem (and LaTeX label)
    title: str  # "" for none
    corner: str  # header of the label column
    columns: list[str]
    rows: list[Row]
    notes: list[str] = field(default_factory=list)
    align: str = ""  # one of l/r/c per column, label column first; "" = label left, values right
    legend: list[tuple[str, str]] = field(default_factory=list)  # ("A", run id): what a name stands for
    notes_heading: str = ""  # a heading above the notes in Markdown ("" for none)
    csv_stats: bool = False  # CSV: every value column as rate/successes/trials/ci/short, with the row kind
    csv_plain: tuple[str, ...] = ()  # with csv_stats: columns (text, differences) written as one CSV column
    always_ci: bool = False  # measured cells show their Wilson interval whatever the caller asks

    @property
    def alignment(self) -> str:
        """One of ``l``/``r``/``c`` per column, the label column first."""
        return self.align or "l" + "r" * len(self.columns)


def mark_best(values: list[float | None], comparable: list[bool]) -> list[bool]:
    """Which of ``values`` is the best (highest; ties to 4 decimals all are): only among comparable
    values, and only when more than one value is shown."""
    shown = [v for v in values if v is not None]
    pool = [v for v, ok in zip(values, comparable, strict=True) if v is not None and ok]
    if len(shown) < 2 or not pool:
        return [False] * len(values)
    best = f"{max(pool):.4f}"
    return [v is not None and f"{v:.4f}" == best for v in values]
