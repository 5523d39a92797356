"""The registered suite families: one line per family.

The table reads each family's record from its own module, never through the :mod:`gdbench.families`
package (the recipe built on top of this table and of :mod:`gdbench.families.init_states`).
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from gdbench.errors import UnknownNameError
from gdbench.families.base import Family
from gdbench.families.kitchen import FAMILY as KITCHEN
from gdbench.families.metaworld import FAMILY as METAWORLD
from gdbench.families.official import FAMILY as OFFICIAL
from gdbench.families.tabletop import FAMILY as TABLETOP
from gdbench.suites.spec import SuiteSpec, TaskSpec

FAMILIES: Mapping[str, Family] = MappingProxyType({f.name: f for f in (
    TABLETOP,
    KITCHEN,
    METAWORLD,
    OFFICIAL,
)})


def get_family(name: str) -> Family:
    """The record of family ``name``."""
    if name not in FAMILIES:
        raise UnknownNameError("suite family", name, list(FAMILIES))
    return FAMILIES[name]


def family_of(suite_or_task: SuiteSpec | TaskSpec) -> Family:
    """The record of a suite's or a task's family."""
    return get_family(suite_or_task.family)
