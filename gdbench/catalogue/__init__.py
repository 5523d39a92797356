"""The object and fixture catalogue: data, no simulator.

``CATALOGUE`` maps every stable kind name that suite files use to the function building its
:class:`ObjectModel`: the table-top objects and fixtures (:mod:`gdbench.catalogue.tabletop`) and
the kitchen fixtures and objects (:mod:`gdbench.catalogue.kitchen`), assembled once here.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from types import MappingProxyType

from gdbench.catalogue.kitchen import KITCHEN
from gdbench.catalogue.model import RGBA, Geom, Grasp, ObjectModel, Part, Region
from gdbench.catalogue.tabletop import TABLETOP

_overlap = TABLETOP.keys() & KITCHEN.keys()
assert not _overlap, f"kinds defined twice: {sorted(_overlap)}"

CATALOGUE: Mapping[str, Callable[[], ObjectModel]] = MappingProxyType({**TABLETOP, **KITCHEN})


def build_model(kind: str) -> ObjectModel:
    """The :class:`ObjectModel` of a catalogue entry (KeyError if unknown)."""
    return CATALOGUE[kind]()


__all__ = ["CATALOGUE", "RGBA", "Geom", "Grasp", "ObjectModel", "Part", "Region", "build_model"]
