"""Goal predicates evaluated on simulator state (their syntax and thresholds: :mod:`gdbench.suites.goals`).

Relations between an object and a region:

* ``On(a, b[.region])``: ``a`` touches ``b`` and ``a``'s centre lies above ``b``'s support
  region (default ``top``) within its horizontal extent;
* ``In(a, b[.region])``: ``a``'s centre lies inside ``b``'s container region (default
  ``inside``) and ``a`` touches ``b``;
* ``On(a, b.region)`` for a patch of the table beside ``b`` (the stove's ``front``, a plate's
  ``right``): ``a`` rests on the table with its centre inside the patch.

The region may belong to a moving part (``In(bowl, drawer_cabinet.top_drawer)``: the drawer's
``inside``), evaluated in the part's current frame. Joint states of a fixture's part:

* ``Open(x.part)`` / ``Close(x.part)``: the joint is within 10% of its open end / 5% of its closed end;
* ``TurnOn(x.part)`` / ``TurnOff(x.part)``: a knob or switch past half its travel / within 10%
  of off; for a part with RoboCasa-style absolute thresholds (``Part.on_range``: a stove knob,
  a faucet handle), on is the joint inside that range and off outside it.

The hand's distance (RoboCasa's "gripper far from the object"):

* ``Away(a)`` / ``Away(x.part)``: the grip site is more than 25 cm from object ``a``'s centre, or
  more than 15 cm from the part's frame (a push button).

Everything reads only simulator state: contacts, body poses and joint positions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gdbench.geometry import quat_to_mat
from gdbench.suites.goals import JOINT_STATES, Predicate

TABLE = -2  # the table's index in contact pairs (objects are 0.., the robot and world -1)


@dataclass(frozen=True)
class Snapshot:
    """What predicates read: frame poses (objects, then parts), contacts between objects, joint positions."""

    pos: np.ndarray
    quat: np.ndarray
    contacts: set[tuple[int, int]]
    qpos: np.ndarray
    eef: np.ndarray | None = None  # the grip site's world position


@dataclass(frozen=True)
class BoundRelation:
    """``On``/``In`` resolved against object indices (for contact) and a frame index (for the region)."""

    predicate: Predicate
    subject: int
    target: int
    frame: int
    center: np.ndarray  # region centre in the frame
    half: np.ndarray  # region half-size
    table: bool = False  # a patch of the table beside the target: rest on the table, not on the target
    tol: float = 0.01

    def holds(self, s: Snapshot) -> bool:
        a, b = self.subject, TABLE if self.table else self.target
        if ((a, b) if a < b else (b, a)) not in s.contacts:
            return False
        f = self.frame
        rel = quat_to_mat(s.quat[f]).T @ (s.pos[a] - s.pos[f]) - self.center
        if abs(rel[0]) > self.half[0] + self.tol or abs(rel[1]) > self.half[1] + self.tol:
            return False
        if self.predicate.name == "On":
            return bool(rel[2] > 0.0)
        return bool(abs(rel[2]) <= self.half[2] + self.tol)


@dataclass(frozen=True)
class BoundJointState:
    """``Open``/``Close``/``TurnOn``/``TurnOff`` resolved to a joint's qpos address and range."""

    predicate: Predicate
    qpos_adr: int
    closed: float
    opened: float
    on_range: tuple[float, float] | None = None

    def openness(self, s: Snapshot) -> float:
        return float((s.qpos[self.qpos_adr] - self.closed) / (self.opened - self.closed))

    def holds(self, s: Snapshot) -> bool:
        if self.on_range is not None and self.predicate.name in ("TurnOn", "TurnOff"):
            q = float(s.qpos[self.qpos_adr])
            on = self.on_range[0] <= q <= self.on_range[1]
            return on if self.predicate.name == "TurnOn" else not on
        op, threshold = JOINT_STATES[self.predicate.name]
        x = self.openness(s)
        return x >= threshold if op == "ge" else x <= threshold


@dataclass(frozen=True)
class BoundAway:
    """``Away`` resolved to a frame index and a distance."""

    predicate: Predicate
    frame: int
    distance: float

    def holds(self, s: Snapshot) -> bool:
        if s.eef is None:
            raise ValueError("Away needs the grip site's position in the snapshot")
        return bool(np.linalg.norm(s.eef - s.pos[self.frame]) > self.distance)
