"""The object and fixture catalogue: data, no simulator.

``CATALOGUE`` maps every stable kind name that suite files use to the function building its
:class:`ObjectModel`: the table-top objects and fixtures (:mod:`gdbench.catalogue.tabletop`,
:mod:`gdbench.catalogue.articulated`) and the kitchen fixtures and objects (:mod:`gdbench.catalogue.kitchen`), assembled once here.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from types import MappingProxyType

from gdbench.catalogue.articulated import ARTICULATED
from gdbench.catalogue.kitchen import KITCHEN
from gdbench.catalogue.model import RGBA, Geom, Grasp, ObjectModel, Part, Region
from gdbench.catalogue.tabletop import TABLETOP

_PARTS = (TABLETOP, ARTICULATED, KITCHEN)
_twice = sorted(k for i, a in enumerate(_PARTS) for b in _PARTS[i + 1:] for k in a.keys() & b.keys())
assert not _twice, f"kinds defined twice: {_twice}"

CATALOGUE: Mapping[str, Callable[[], ObjectModel]] = MappingProxyType({k: v for part in _PARTS for k, v in part.items()})


def build_model(kind: str) -> ObjectModel:
    """The :class:`ObjectModel` of a catalogue entry (KeyError if unknown)."""
    return CATALOGUE[kind]()


__all__ = ["CATALOGUE", "RGBA", "Geom", "Grasp", "ObjectModel", "Part", "Region", "build_model"]
