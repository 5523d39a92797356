"""The registered suite families: one line per family."""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from gdbench.errors import UnknownNameError
from gdbench.families import kitchen, metaworld, official, tabletop
from gdbench.families.base import Family
from gdbench.suites.spec import SuiteSpec, TaskSpec

FAMILIES: Mapping[str, Family] = MappingProxyType({f.name: f for f in (
    tabletop.FAMILY,
    kitchen.FAMILY,
    metaworld.FAMILY,
    official.FAMILY,
)})


def get_family(name: str) -> Family:
    """The record of family ``name``."""
    if name not in FAMILIES:
        raise UnknownNameError("suite family", name, list(FAMILIES))
    return FAMILIES[name]


def family_of(suite_or_task: SuiteSpec | TaskSpec) -> Family:
    """The record of a suite's or a task's family."""
    return get_family(suite_or_task.family)
