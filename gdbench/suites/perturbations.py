"""Perturbation axes and levels: the data every part of a robustness run shares (no simulator here).

A perturbation is ``AXIS=LEVEL`` (``camera=medium``). It changes a frozen trial, never picks another:
trial *i* of a task perturbed is compared with clean trial *i*, episode for episode. What it does to
a trial is a pure function of (suite, task, trial, axis, level): every random draw comes from
:func:`perturbation_rng`, seeded by those five values only, so the same trial gets the same
perturbed scene in any process, worker count or order.

Three kinds, applied in three places:

* ``scene``: the env changes the simulated scene after restoring the frozen state (camera poses,
  lights, colours, distractor objects, the robot's initial joints, object positions); the family's
  env says which axes it supports (:func:`supported`), and builds with the run's perturbations
  (``build_env(..., perturbations=...)``);
* ``observation``: the runner changes what the policy receives (image noise, blur, JPEG, dropped
  frames); the simulation is untouched;
* ``language``: the runner changes the instruction the policy is given (a paraphrase listed in the
  suite file, or templated noise).

The level values below are the parameters each implementation reads (``Perturbation.params``).
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from gdbench.errors import SettingError, choices_text, did_you_mean

KINDS = ("scene", "observation", "language")
PHYSICAL = ("robot_init", "object_shift", "distractors")  # axes that change the physics (solvability checked)


@dataclass(frozen=True)
class Axis:
    """One perturbation axis: its kind, the families it is defined for, its named levels."""

    name: str
    kind: str
    description: str
    levels: Mapping[str, Mapping[str, Any]]  # level name -> parameters
    families: tuple[str, ...] = ("libero", "robocasa", "metaworld")


def _axis(name: str, kind: str, description: str, levels: dict[str, dict[str, Any]],
          families: tuple[str, ...] = ("libero", "robocasa", "metaworld")) -> Axis:
    return Axis(name, kind, description, MappingProxyType({k: MappingProxyType(v) for k, v in levels.items()}),
                families)


AXES: Mapping[str, Axis] = MappingProxyType({a.name: a for a in (
    _axis("camera", "scene", "the policy's cameras moved: yaw and pitch about the point they look at (degrees, "
          "sign drawn per trial) and the distance to it (metres, sign drawn per trial); wrist cameras stay",
          {"small": {"yaw_deg": 5.0, "pitch_deg": 3.0, "distance_m": 0.03},
           "medium": {"yaw_deg": 10.0, "pitch_deg": 6.0, "distance_m": 0.07},
           "large": {"yaw_deg": 20.0, "pitch_deg": 10.0, "distance_m": 0.15}}),
    _axis("lighting", "scene", "the scene's lights: intensity scaled, direction turned, colour tinted",
          {"dim": {"intensity": 0.45}, "bright": {"intensity": 1.7},
           "direction": {"intensity": 1.0, "turn_deg": 60.0},
           "colour": {"intensity": 1.0, "tint": (1.0, 0.75, 0.55)}}),
    _axis("texture", "scene", "table and background (floor, walls) colours replaced by colours drawn per trial",
          {"table": {"table": True, "background": False}, "background": {"table": False, "background": True},
           "both": {"table": True, "background": True}}, ("libero", "robocasa")),
    _axis("distractors", "scene", "extra objects on free table space, never part of the goal and never touching "
          "the goal's objects at the start",
          {"one": {"count": 1}, "three": {"count": 3}}, ("libero", "robocasa")),
    _axis("robot_init", "scene", "the robot's initial joint positions offset (radians, per joint, drawn per trial; "
          "the gripper untouched)",
          {"small": {"joint_std_rad": 0.05}, "medium": {"joint_std_rad": 0.1}, "large": {"joint_std_rad": 0.2}}),
    _axis("object_shift", "scene", "the task's movable objects shifted on the table beyond the frozen placement "
          "(metres, direction drawn per trial), kept collision-free and reachable",
          {"small": {"shift_m": 0.03}, "medium": {"shift_m": 0.06}, "swap": {"swap": True}},
          ("libero", "robocasa", "metaworld", "official_libero")),
    _axis("language", "language", "the instruction replaced: a paraphrase listed in the suite file (drawn per "
          "trial), or templated noise (filler words, a typo, case changes)",
          {"paraphrase": {"source": "paraphrases"}, "noise": {"source": "template"}},
          ("libero", "robocasa", "metaworld", "official_libero")),
    _axis("sensor", "observation", "what the policy's cameras deliver degraded: Gaussian pixel noise, blur, JPEG "
          "compression, or dropped frames (the previous frame repeated)",
          {"noise": {"sigma": 12.0}, "blur": {"sigma_px": 1.5}, "jpeg": {"quality": 20},
           "dropped_frames": {"drop_p": 0.3}},
          ("libero", "robocasa", "metaworld", "official_libero")),
)})


@dataclass(frozen=True, order=True)
class Perturbation:
    """``axis=level`` (validated on creation)."""

    axis: str
    level: str
    params: Mapping[str, Any] = field(default_factory=dict, compare=False, repr=False, hash=False)

    def __post_init__(self) -> None:
        if self.axis not in AXES:
            raise SettingError("perturb", f"unknown perturbation axis {self.axis!r}{did_you_mean(self.axis, AXES)}; "
                               f"valid axes: {choices_text(AXES)}")
        levels = AXES[self.axis].levels
        if self.level not in levels:
            raise SettingError("perturb", f"unknown level {self.level!r} of perturbation axis {self.axis!r}"
                               f"{did_you_mean(self.level, levels)}; valid levels: {choices_text(levels)}")
        object.__setattr__(self, "params", levels[self.level])

    @property
    def kind(self) -> str:
        return AXES[self.axis].kind

    @property
    def key(self) -> str:
        return f"{self.axis}={self.level}"

    def __str__(self) -> str:
        return self.key


def parse_perturbation(text: str) -> Perturbation:
    """``"camera=medium"`` -> :class:`Perturbation` (a clear error naming the valid axes and levels)."""
    axis, sep, level = str(text).partition("=")
    if not sep or not axis.strip() or not level.strip():
        raise SettingError("perturb", f"--perturb takes AXIS=LEVEL, got {text!r}; valid axes: {choices_text(AXES)}")
    return Perturbation(axis.strip(), level.strip())


def perturbation_set(items: Iterable[str | Perturbation]) -> tuple[Perturbation, ...]:
    """The run's perturbations, in canonical (axis) order; an axis at most once."""
    out = sorted(p if isinstance(p, Perturbation) else parse_perturbation(p) for p in items)
    axes = [p.axis for p in out]
    twice = sorted({a for a in axes if axes.count(a) > 1})
    if twice:
        raise SettingError("perturb", f"perturbation axis {twice[0]!r} given more than once; combine different axes")
    return tuple(out)


def keys(perturbations: Iterable[Perturbation]) -> list[str]:
    """``["camera=medium", ...]``: how run.json and episodes record them."""
    return [p.key for p in perturbations]


def supported(axis: str, family: str) -> bool:
    return family in AXES[axis].families


def check_family(perturbations: Iterable[Perturbation], family: str, suite: str) -> None:
    """Refuse an axis the suite's family does not define, naming the ones it does."""
    for p in perturbations:
        if not supported(p.axis, family):
            valid = [a for a in AXES if supported(a, family)]
            raise SettingError("perturb", f"perturbation axis {p.axis!r} is not defined for suite {suite!r} "
                               f"(family {family}); valid axes there: {', '.join(valid)}")


def perturbation_seed(suite: str, task: str, trial: int, axis: str, level: str) -> int:
    """The seed of every random draw of ``axis=level`` on trial ``trial`` of ``suite/task`` (stable
    across processes, platforms and Python versions: SHA-256, not ``hash``)."""
    digest = hashlib.sha256(f"gdbench-perturb/{suite}/{task}/{int(trial)}/{axis}/{level}".encode()).digest()
    return int.from_bytes(digest[:8], "little")


def perturbation_rng(suite: str, task: str, trial: int, axis: str, level: str) -> np.random.Generator:
    """The generator for ``axis=level`` on one trial (see :func:`perturbation_seed`)."""
    return np.random.default_rng(perturbation_seed(suite, task, trial, axis, level))
