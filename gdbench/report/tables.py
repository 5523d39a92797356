"""Compatibility names for ``gdbench run``'s end-of-run summary (it imports them from here).

The report pipeline lives in :mod:`gdbench.report.load`, :mod:`~gdbench.report.aggregate`,
:mod:`~gdbench.report.layouts`, :mod:`~gdbench.report.render` and :mod:`~gdbench.report.pipeline`;
import from those. This module goes once the ``run`` command does.
"""

from gdbench.report.aggregate import aggregate
from gdbench.report.load import load_episodes
from gdbench.report.pipeline import suite_summary as format_suite_table_text

__all__ = ["aggregate", "format_suite_table_text", "load_episodes"]
