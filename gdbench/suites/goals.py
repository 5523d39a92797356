"""Goal predicates as suite files write them: their syntax, parsing and thresholds (data, no simulator).

``On(a, b[.region])``, ``In(a, b[.region])``, joint states ``Open``/``Close``/``TurnOn``/``TurnOff
(fixture.part)`` and ``Away(a[.part])``; what each means is evaluated on simulator state by
:mod:`gdbench.sim.predicates`. The thresholds live here, once, so that scripted experts (which
never see the simulator) and the evaluation use the same numbers.
"""

from __future__ import annotations

import difflib
import re
from dataclasses import dataclass

RELATIONS = {"On": "top", "In": "inside"}
# joint predicate -> (compare "ge"/"le", threshold on openness 0 = closed .. 1 = open)
JOINT_STATES = {"Open": ("ge", 0.9), "Close": ("le", 0.05), "TurnOn": ("ge", 0.5), "TurnOff": ("le", 0.1)}
AWAY_OBJECT, AWAY_PART = 0.25, 0.15  # metres (RoboCasa: gripper_obj_far th=0.25, button far th=0.15)
PREDICATES = (*RELATIONS, *JOINT_STATES, "Away")
_BINARY = re.compile(r"^\s*([A-Za-z_]+)\s*\(\s*([\w.]+)\s*,\s*([\w.]+)\s*\)\s*$")
_UNARY = re.compile(r"^\s*([A-Za-z_]+)\s*\(\s*([\w]+)\.([\w]+)\s*\)\s*$")
_AWAY = re.compile(r"^\s*Away\s*\(\s*([\w]+)(?:\.([\w]+))?\s*\)\s*$")


@dataclass(frozen=True)
class Predicate:
    """A parsed goal predicate; joint predicates have ``target == ""`` and the part in ``region``."""

    name: str
    subject: str
    target: str
    region: str

    @property
    def is_joint(self) -> bool:
        return self.name in JOINT_STATES

    @property
    def text(self) -> str:
        if self.name == "Away":
            return f"Away({self.subject}.{self.region})" if self.region else f"Away({self.subject})"
        if self.is_joint:
            return f"{self.name}({self.subject}.{self.region})"
        return f"{self.name}({self.subject}, {self.target}.{self.region})"


def _unknown(name: str, text: str) -> ValueError:
    close = difflib.get_close_matches(name, list(PREDICATES), n=1, cutoff=0.5)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return ValueError(f"unknown predicate {name!r}{hint} in goal {text!r}; valid predicates: {', '.join(PREDICATES)}")


def parse_predicate(text: str) -> Predicate:
    """Parse ``On(a, b[.region])``, ``In(...)``, ``Open(fixture.part)`` etc. or ``Away(a[.part])``;
    ValueError with the reason."""
    m = _AWAY.match(text)
    if m:
        return Predicate("Away", m.group(1), "", m.group(2) or "")
    m = _BINARY.match(text)
    if m:
        name, subject, target = m.groups()
        if name in JOINT_STATES:
            raise ValueError(f"goal {text!r}: {name} takes one argument, a fixture's part (e.g. {name}(cabinet.top_drawer))")
        if name not in RELATIONS:
            raise _unknown(name, text)
        if "." in subject:
            raise ValueError(f"goal {text!r}: the subject {subject!r} must be an object, not a region")
        region = RELATIONS[name]
        if "." in target:
            target, region = target.split(".", 1)
        return Predicate(name, subject, target, region)
    m = _UNARY.match(text)
    if m:
        name, subject, part = m.groups()
        if name in RELATIONS:
            raise ValueError(f"goal {text!r}: {name} takes two arguments, e.g. {name}(bowl, plate)")
        if name not in JOINT_STATES:
            raise _unknown(name, text)
        return Predicate(name, subject, "", part)
    raise ValueError(
        f"cannot parse goal {text!r}: expected On(a, b), In(a, b.region) or a joint state such as Open(cabinet.top_drawer)"
    )
