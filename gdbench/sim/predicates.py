"""Goal predicates: parsing ``On(a, b)`` / ``In(a, b.region)`` and evaluating them on a scene.

``On(a, b[.region])``: ``a`` touches ``b`` and ``a``'s centre lies above ``b``'s support region
(default region ``top``) within its horizontal extent. ``In(a, b[.region])``: ``a``'s centre lies
inside ``b``'s container region (default ``inside``) and ``a`` touches ``b``. Both read only
simulator state (contacts and body poses).
"""

from __future__ import annotations

import difflib
import re
from dataclasses import dataclass

import numpy as np

from gdbench.geometry import quat_to_mat

PREDICATES = {"On": "top", "In": "inside"}
_PATTERN = re.compile(r"^\s*([A-Za-z_]+)\s*\(\s*([\w.]+)\s*,\s*([\w.]+)\s*\)\s*$")


@dataclass(frozen=True)
class Predicate:
    """A parsed goal predicate."""

    name: str
    subject: str
    target: str
    region: str

    @property
    def text(self) -> str:
        return f"{self.name}({self.subject}, {self.target}.{self.region})"


def parse_predicate(text: str) -> Predicate:
    """Parse ``Name(subject, target[.region])``; ValueError with the reason otherwise."""
    m = _PATTERN.match(text)
    if not m:
        raise ValueError(f"cannot parse goal {text!r}: expected the form On(a, b) or In(a, b.region)")
    name, subject, target = m.groups()
    if name not in PREDICATES:
        close = difflib.get_close_matches(name, list(PREDICATES), n=1, cutoff=0.5)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValueError(
            f"unknown predicate {name!r}{hint} in goal {text!r}; "
            f"valid predicates: {', '.join(PREDICATES)}"
        )
    if "." in subject:
        raise ValueError(f"goal {text!r}: the subject {subject!r} must be an object, not a region")
    region = PREDICATES[name]
    if "." in target:
        target, region = target.split(".", 1)
    return Predicate(name, subject, target, region)


@dataclass(frozen=True)
class BoundPredicate:
    """A predicate resolved against a scene's object indices and region geometry."""

    predicate: Predicate
    subject: int
    target: int
    center: np.ndarray  # region centre in the target's frame
    half: np.ndarray  # region half-size
    tol: float = 0.01

    def holds(self, pos: np.ndarray, quat: np.ndarray, contacts: set[tuple[int, int]]) -> bool:
        a, b = self.subject, self.target
        pair = (a, b) if a < b else (b, a)
        if pair not in contacts:
            return False
        rel = quat_to_mat(quat[b]).T @ (pos[a] - pos[b]) - self.center
        if abs(rel[0]) > self.half[0] + self.tol or abs(rel[1]) > self.half[1] + self.tol:
            return False
        if self.predicate.name == "On":
            return bool(rel[2] > 0.0)
        return bool(abs(rel[2]) <= self.half[2] + self.tol)
