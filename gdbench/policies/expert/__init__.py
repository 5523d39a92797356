"""Scripted expert: privileged-state skills composed per task by walking its goal predicates.

It reads poses from ``obs["privileged"]`` and object geometry from ``TaskInfo.objects`` and drives
the OSC_POSE controller with one closed-loop skill per goal: pick and place for ``On`` / ``In``
(:mod:`.place`, :mod:`.grasp`; pushing when the object has no grasp, :mod:`.push`), joint goals
with the family's joint skills (:mod:`.articulated`, :mod:`.doors`, :mod:`.kitchen`). ``Away``
goals are met last by taking the hand back towards home and up.

Each skill declares its phases as data: a :class:`~.phases.Ladder` of frozen
:class:`~.phases.Phase` records (name, target, exit test, timeout, the phase that follows), run one
step at a time on the skill's step type (its geometry at that step and its typed state, such as the
pick's :class:`~.grasp.Grasp`). The skills live for one goal: each goal starts afresh at
``approach``.

What differs between families is one :class:`RobotSkills` record per family (:data:`ROBOTS`): the
action layout (the kitchens' PandaOmron keeps its base still and its torso held), where "home"
is, whether RoboCasa-style fixture rules apply (cavities entered and emptied from the front), and
which joint skills are tried, in order.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from gdbench.errors import PolicySetupError, did_you_mean
from gdbench.geometry import quat_to_mat, rot_z
from gdbench.policies.base import Requirements, TaskInfo
from gdbench.policies.expert.articulated import TableJoints, openness
from gdbench.policies.expert.kitchen import KitchenJoints
from gdbench.policies.expert.motion import HOME, JOINT_SKILLS, OPEN, Goal, Hand, Scene, Step
from gdbench.policies.expert.phases import Progress
from gdbench.policies.expert.place import PickPlace
from gdbench.policies.expert.push import Push


class JointSkills(Protocol):
    """A set of joint skills: a step for the goal, or None when another set serves it."""

    def step(self, scene: Scene, hand: Hand, ph: Progress, goal: Goal, pos: np.ndarray, rot: np.ndarray
             ) -> Step | None: ...


@dataclass(frozen=True)
class RobotSkills:
    """How the expert drives one family's robot and which of its skills apply."""

    action_dim: int
    base_action: tuple[float, ...]  # the action's leading entries the arm's 7 follow (a mobile base's)
    home_at_start: bool  # home is where the hand starts (a mobile robot's stand), not HOME
    kitchen_fixtures: bool  # RoboCasa-style fixtures: cavities entered (and emptied) from the front
    joint_skills: tuple[Callable[[], JointSkills], ...]  # tried in order for a joint goal
    rim_facing_robot: bool = True  # rims pinched facing the robot, or where the wrist needs no turn


ROBOTS: dict[str, RobotSkills] = {
    "libero": RobotSkills(7, (), home_at_start=False, kitchen_fixtures=False, joint_skills=(TableJoints,)),
    # PandaOmron: base still (arm mode), torso held
    "robocasa": RobotSkills(12, (0.0, 0.0, 0.0, 0.0, -1.0), home_at_start=True, kitchen_fixtures=True,
                      joint_skills=(KitchenJoints, TableJoints)),
    # the official LIBERO's Panda (robosuite 1.4, the same OSC_POSE scales and grip-site frame); its
    # robot stands where each scene puts it (tables of several heights, the floor): home is the start
    "official_libero": RobotSkills(7, (), home_at_start=True, kitchen_fixtures=False, joint_skills=(TableJoints,),
                                   rim_facing_robot=False),
}
RELATION_GOALS = ("On", "In")


def with_drawers_opened(goals: tuple[tuple[str, str, str, str], ...], objects: dict[str, dict[str, Any]],
                        priv: dict[str, Any]) -> tuple[tuple[str, str, str, str], ...]:
    """The goals, with a closed drawer opened before something is put in it when the task does not
    say so (the official LIBERO's "open the top drawer and put the bowl inside" has only the ``In``
    goal); ``priv``: the first observation's privileged state (a drawer already open stays so)."""
    out: list[tuple[str, str, str, str]] = []
    for g in goals:
        pred, _, target, region = g
        part = objects.get(target, {}).get("parts", {}).get(region) if pred == "In" else None
        opening = ("Open", target, "", region)
        if (part is not None and part["joint"] == "slide" and opening not in goals and opening not in out
                and openness(part, float(priv[f"{target}.{region}"][7])) < 0.5):
            out.append(opening)
        out.append(g)
    return tuple(out)


def closing_last(goals: tuple[tuple[str, str, str, str], ...]) -> tuple[tuple[str, str, str, str], ...]:
    """The goals with each ``Close`` of a fixture's part moved after the last goal that puts something
    in or on that fixture (a BDDL goal lists its predicates in no order: the official LIBERO-10's "put
    the black bowl in the bottom drawer of the cabinet and close it" has the ``Close`` first)."""
    out = list(goals)
    for g in goals:
        if g[0] != "Close":
            continue
        fills = [i for i, h in enumerate(out) if h[0] in RELATION_GOALS and h[2] == g[1]]
        if fills and out.index(g) < fills[-1]:
            out.remove(g)
            out.insert(fills[-1], g)  # (after the removal, fills[-1] is just past that goal)
    return tuple(out)


class ExpertTaskError(PolicySetupError, ValueError):
    """A task the scripted expert cannot serve (its family, action size or a goal predicate)."""


class ScriptedExpert:
    """Privileged scripted expert (see the package docstring)."""

    requirements = Requirements(cameras=(), privileged=True, replan_every=1)
    families = tuple(ROBOTS)  # the suite families it can act in (a run of another is refused before it starts)

    def __init__(self, carry_clearance: float = 0.08, noise: float = 0.0, seed: int = 0, chunk: int = 1,
                 replan_every: int | None = None) -> None:
        for name, value, top in (("carry_clearance", carry_clearance, 0.5), ("noise", noise, 10.0)):
            if not 0.0 <= float(value) <= top:  # nan fails too
                raise ValueError(f"{name} must be between 0 and {top}, got {value!r}")
        # the chunked interface (for latency runs): each answer is the expert's action held for ``chunk`` steps
        # (a zero-order hold), of which ``replan_every`` run before the next query
        n = int(chunk) if replan_every is None else int(replan_every)
        if int(chunk) < 1 or not 1 <= n <= int(chunk):
            raise ValueError(f"chunk must be >= 1 and replan_every in 1..chunk, got chunk={chunk!r}, "
                             f"replan_every={replan_every!r}")
        self.chunk = int(chunk)
        if (self.chunk, n) != (1, 1):
            self.requirements = dataclasses.replace(ScriptedExpert.requirements, replan_every=n)
        self.carry_clearance = float(carry_clearance)
        self.noise = float(noise)
        self.base_seed = int(seed)
        self.task: TaskInfo | None = None

    def reset(self, task: TaskInfo) -> None:
        robot = ROBOTS.get(task.family)
        if robot is None:
            raise ExpertTaskError(f"the scripted expert serves the families {', '.join(ROBOTS)}, not "
                                  f"{task.family!r}{did_you_mean(task.family, ROBOTS)} (task {task.task})")
        for g in task.goal:
            if g[0] not in (*RELATION_GOALS, "Away", *JOINT_SKILLS):
                raise ExpertTaskError(f"the scripted expert has no skill for predicate {g[0]!r} (task {task.task})")
        if task.action_dim != robot.action_dim:
            raise ExpertTaskError(f"the scripted expert drives the {task.family} robot with a {robot.action_dim}-D "
                                  f"action, but task {task.task} has a {task.action_dim}-D one")
        self.robot = robot
        self.away = any(g[0] == "Away" for g in task.goal)
        self.goals = tuple(g for g in task.goal if g[0] != "Away")
        self.task = dataclasses.replace(task, goal=self.goals)
        self.rng = np.random.default_rng(task.seed)
        self.goal_index = 0
        self.hand: Hand | None = None
        self._start_goal()

    def _start_goal(self) -> None:
        """Fresh skills (and their state) for the goal at ``goal_index``, from its first phase."""
        robot = self.robot
        self.phase = Progress()
        self.pick = PickPlace(self.carry_clearance, robot.kitchen_fixtures, robot.rim_facing_robot)
        self.push = Push()
        self.joints = tuple(make() for make in robot.joint_skills)

    def close(self) -> None:
        pass

    def act(self, obs: dict[str, Any]) -> np.ndarray:
        assert self.task is not None, "reset(task) must be called before act()"
        priv = obs["privileged"]
        eef = np.asarray(priv["eef"], dtype=np.float64)
        pos, rot = eef[:3], quat_to_mat(eef[3:])
        if self.hand is None:
            # hand pointing straight down, fingers closing along its local x (= world y at yaw 0)
            self.hand = Hand(pos.copy() if self.robot.home_at_start else np.asarray(HOME, dtype=np.float64))
            self.goals = with_drawers_opened(closing_last(self.goals), self.task.objects, priv)
            self.task = dataclasses.replace(self.task, goal=self.goals)
        hand = self.hand
        hand.rot = rot
        if self.goal_index >= len(self.goals):
            # done: hold, or (Away goals) take the hand back towards home and up
            target = hand.home + np.array([-0.08, 0.0, 0.12]) if self.away else pos
            r_des, grip = rot, OPEN
        else:
            target, r_des, grip = self._step(Scene(self.task.objects, priv), hand, pos, rot)
            if self.phase.finished:
                self.goal_index += 1
                self._start_goal()
        action = hand.servo(pos, rot, target, r_des, grip)
        clean = np.clip(action, -1.0, 1.0)
        if self.noise > 0:
            action[:6] += self.rng.normal(0.0, self.noise, 6)
        action = np.clip(action, -1.0, 1.0)
        if self.robot.base_action:
            action, clean = (np.concatenate([self.robot.base_action, a]) for a in (action, clean))
        self.clean_action = clean  # what the expert meant before the noise: a demo's label (DART)
        return np.repeat(action[None], self.chunk, axis=0)

    def _step(self, scene: Scene, hand: Hand, pos: np.ndarray, rot: np.ndarray) -> Step:
        """One step of the skill for the current goal; the orientation as a matrix."""
        goal = Goal(*self.goals[self.goal_index], index=self.goal_index, goals=self.goals)
        if goal.pred in JOINT_SKILLS:
            for skills in self.joints:
                step = skills.step(scene, hand, self.phase, goal, pos, rot)
                if step is not None:
                    return step
            raise AssertionError(f"no joint skill for {goal}")  # the table's set serves every joint goal
        skill = self.push if scene.objects[goal.subject]["grasp"] is None else self.pick
        target, yaw, grip = skill.step(scene, hand, self.phase, goal, pos)
        # a yaw about the top-down hand, or (while turning between skills) a full orientation
        return target, yaw if isinstance(yaw, np.ndarray) else rot_z(yaw) @ hand.r0, grip


__all__ = ["ROBOTS", "ExpertTaskError", "RobotSkills", "ScriptedExpert", "closing_last", "with_drawers_opened"]
