"""Skills as data: each skill of the scripted expert declares its phases in a table (a
:class:`Ladder` of frozen :class:`Phase` records: name, target, exit test, timeout, the phase that
follows) and keeps its own typed state; :meth:`Ladder.step` runs the phase at work for one step.

One step of a phase: the hand's speed limit is set (when the phase declares one), its target is
computed (the step returned), then its exit test is asked: ``True`` moves on to the phase's
``then``, a phase name branches there instead, ``False`` stays, unless the phase has run more than
``timeout`` steps (then it moves on to ``then`` as well). Exit tests run before the timeout, so a
branch (a failed grasp, a goal met before it was started) wins over it; an exit test that must lose
to the timeout checks the step count itself. An ``eager`` phase acts on the step it is entered
(its step replaces the one of the phase it followed). Entering a phase counts its steps from 0;
each skill counts the step (``ph.steps += 1``) before it runs its ladder.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np

from gdbench.policies.expert.motion import Goal, Hand, Scene, Step

NEXT_GOAL = "next_goal"  # the ``then`` of a skill's last phase: its goal is met, the expert moves on


@dataclass
class Progress:
    """The phase of the skill at work, the steps spent in it, and whether the goal is done."""

    name: str = "approach"
    steps: int = 0
    finished: bool = False

    def enter(self, name: str) -> None:
        self.name = name
        self.steps = 0

    def next_goal(self) -> None:
        """The skill has met its goal: the expert moves on (the next skill starts at ``approach``)."""
        self.enter("approach")
        self.finished = True


class SkillStep:
    """What a phase's target and exit test read at one step: the skill's inputs (a skill's own
    step type adds its geometry of the step and its typed state)."""

    def __init__(self, scene: Scene, hand: Hand, ph: Progress, goal: Goal, pos: np.ndarray) -> None:
        self.scene = scene
        self.hand = hand
        self.ph = ph
        self.goal = goal
        self.pos = pos

    @property
    def steps(self) -> int:
        """The steps spent in the current phase, this one included."""
        return self.ph.steps


S = TypeVar("S", bound=SkillStep)


def never(_: SkillStep) -> bool:
    """The exit test of a phase that only its timeout ends."""
    return False


def held(n: int) -> Callable[[SkillStep], bool]:
    """The exit test of a phase that lasts ``n`` steps (closing the gripper, letting go)."""
    def done(c: SkillStep) -> bool:
        return c.steps >= n
    return done


@dataclass(frozen=True)
class Phase(Generic[S]):
    """One phase of a skill: where the hand goes, and when the skill moves on (module docstring)."""

    name: str
    target: Callable[[S], Step]  # the hand's target, orientation and gripper command at this step
    exit: Callable[[S], bool | np.bool_ | str] = never  # true: on to ``then``; a phase's name: there
    timeout: int | Callable[[S], int] | None = None  # steps after which it moves on to ``then`` anyway
    then: str = NEXT_GOAL
    speed: float | None = None  # the hand's speed limit in it (None: as the previous phase left it)
    eager: bool = False  # acts on the step it is entered

    def timed_out(self, c: S) -> bool:
        limit = self.timeout(c) if callable(self.timeout) else self.timeout
        return limit is not None and c.steps > limit


class Ladder(Generic[S]):
    """A skill's table of phases, by name; every ``then`` names one of them (or :data:`NEXT_GOAL`)."""

    def __init__(self, *phases: Phase[S]) -> None:
        self.phases = {p.name: p for p in phases}
        if len(self.phases) != len(phases):
            raise ValueError(f"phase names repeat in {[p.name for p in phases]}")
        for p in phases:
            if p.then != NEXT_GOAL and p.then not in self.phases:
                raise ValueError(f"phase {p.name!r} moves on to {p.then!r}, which is not one of {list(self.phases)}")

    def __contains__(self, name: str) -> bool:
        return name in self.phases

    def with_phases(self, *phases: Phase[S]) -> Ladder[S]:
        """This ladder with ``phases`` added, or in place of those of the same names."""
        mine = [p for p in self.phases.values() if p.name not in {q.name for q in phases}]
        return Ladder(*mine, *phases)

    def step(self, ph: Progress, c: S) -> Step:
        """One step of the phase at work (``ph.name``), moving ``ph`` on when the phase is over."""
        phase = self.phases.get(ph.name)
        if phase is None:
            raise AssertionError(f"unknown phase {ph.name}")
        if phase.speed is not None:
            c.hand.speed = phase.speed
        step = phase.target(c)
        to = phase.exit(c)
        if not isinstance(to, str):  # a test's verdict (numpy's bools too)
            to = phase.then if to or phase.timed_out(c) else None
        if to is None:
            return step
        if to == NEXT_GOAL:
            ph.next_goal()
            return step
        if to not in self.phases:
            raise AssertionError(f"phase {phase.name} moves on to unknown phase {to}")
        ph.enter(to)
        return self.step(ph, c) if self.phases[to].eager else step


__all__ = ["NEXT_GOAL", "Ladder", "Phase", "Progress", "SkillStep", "held", "never"]
