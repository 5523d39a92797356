"""Scripted expert: privileged-state pick-and-place for ``On`` / ``In`` goals.

It reads object poses from ``obs["privileged"]`` and object geometry from ``TaskInfo.objects``
and drives the OSC_POSE controller with a closed-loop state machine per goal predicate:
approach above the grasp, descend, close, lift to a carry height that clears everything on the
way, carry the object (servoing the *object's* position, not the hand's, onto the target region),
lower, release, retreat. A failed grasp (the object did not come up) is retried. Bowls are
pinched by the rim on the side facing the robot (or the freest side); boxes, cans and bottles
across their narrow axis.

In the kitchens (a 12-D PandaOmron action) the base stands still: the arm's 6-D delta and the
gripper go into RoboCasa's action layout, "home" is where the hand starts, and ``Away`` goals
are met last by taking the hand back towards home and up. Kitchen-only skills (push buttons, the
faucet lever and spout, opening hinged doors, taking things out of a cavity from the front) are
in :mod:`gdbench.policies.kitchen_skills`; only 12-D tasks reach them.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gdbench.geometry import mat_to_axis_angle, quat_to_mat, rot_z
from gdbench.geometry import rotation_angle as _angle
from gdbench.geometry import wrap_half_pi as _wrap_half_pi
from gdbench.policies.base import Requirements, TaskInfo
from gdbench.policies.kitchen_skills import CLOSE, HOLD, OPEN, KitchenSkills

POS_SCALE = 0.05  # metres per unit of OSC position action
ROT_SCALE = 0.5  # radians per unit of OSC rotation action
HOME = (-0.10, 0.0, 1.0)  # world position of the hand at the robot's home pose
TOP_DOWN = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
# joint goal -> (direction, openness at which the skill stops: a margin past the predicate's threshold)
JOINT_SKILLS = {"Open": (1.0, 0.93), "Close": (-1.0, 0.03), "TurnOn": (1.0, 0.62), "TurnOff": (-1.0, 0.05)}


class ScriptedExpert(KitchenSkills):
    """Privileged scripted expert for pick-and-place goals (see module docstring)."""

    requirements = Requirements(cameras=(), privileged=True, replan_every=1)

    def __init__(self, carry_clearance: float = 0.08, noise: float = 0.0, seed: int = 0) -> None:
        self.carry_clearance = float(carry_clearance)
        self.noise = float(noise)
        self.base_seed = int(seed)
        self.task: TaskInfo | None = None

    # ------------------------------------------------------------------ protocol
    def reset(self, task: TaskInfo) -> None:
        for g in task.goal:
            if g[0] not in ("On", "In", "Away", *JOINT_SKILLS):
                raise ValueError(f"the scripted expert has no skill for predicate {g[0]!r} (task {task.task})")
        if task.action_dim not in (7, 12):
            raise ValueError(f"the scripted expert drives the Panda (7-D) or the PandaOmron (12-D), not a "
                             f"{task.action_dim}-D action (task {task.task})")
        self.away = any(g[0] == "Away" for g in task.goal)
        task = TaskInfo(task.suite, task.task, task.instruction, tuple(g for g in task.goal if g[0] != "Away"),
                        task.objects, task.seed, task.trial, task.env, task.action_dim, task.family)
        self.task = task
        self.home = np.asarray(HOME, dtype=np.float64)
        self.rng = np.random.default_rng(task.seed)
        self.goal_index = 0
        self.phase = "approach"
        self.phase_steps = 0
        self.r0: np.ndarray | None = None
        self.grasp: dict[str, Any] = {}
        self.start_bottom = 0.0

    def close(self) -> None:
        pass

    def act(self, obs: dict[str, Any]) -> np.ndarray:
        assert self.task is not None, "reset(task) must be called before act()"
        priv = obs["privileged"]
        eef = np.asarray(priv["eef"], dtype=np.float64)
        pos, rot = eef[:3], quat_to_mat(eef[3:])
        if self.r0 is None:
            if self.task.action_dim == 12:
                self.home = pos.copy()  # a mobile robot's hand starts where its stand puts it
            # hand pointing straight down, fingers closing along its local x (= world y at yaw 0)
            self.r0 = TOP_DOWN.copy()
            self.axis0 = math.atan2(TOP_DOWN[1, 0], TOP_DOWN[0, 0])
        self.rot = rot
        if self.goal_index >= len(self.task.goal):
            # done: hold, or (Away goals) take the hand back towards home and up
            target = self.home + np.array([-0.08, 0.0, 0.12]) if self.away else pos
            r_des, grip = rot, OPEN
        elif self.task.goal[self.goal_index][0] in JOINT_SKILLS:
            kitchen = self._kitchen_joint(priv, pos, rot) if self.task.action_dim == 12 else None
            target, r_des, grip = kitchen if kitchen is not None else self._step_joint(priv, pos, rot)
        else:
            target, yaw, grip = self._step_goal(priv, pos)
            # a yaw about the top-down hand, or (while turning between skills) a full orientation
            r_des = yaw if isinstance(yaw, np.ndarray) else rot_z(yaw) @ self.r0
        action = self._servo(pos, rot, target, r_des, grip)
        if self.noise > 0:
            action[:6] += self.rng.normal(0.0, self.noise, 6)
        action = np.clip(action, -1.0, 1.0)
        if self.task.action_dim == 12:  # base still (arm mode), torso held
            action = np.concatenate([[0.0, 0.0, 0.0, 0.0, -1.0], action])
        return action[None]

    # ------------------------------------------------------------------ control
    def _servo(self, pos: np.ndarray, rot: np.ndarray, target: np.ndarray, r_des: np.ndarray,
               grip: float) -> np.ndarray:
        speed = self.grasp.get("speed", 1.0)
        dp = (target - pos) / POS_SCALE
        n = np.linalg.norm(dp)
        if n > speed:
            dp *= speed / n
        dr = mat_to_axis_angle(r_des @ rot.T) / ROT_SCALE
        m = float(np.max(np.abs(dr)))
        if m > 1.0:
            dr /= m  # scale, not clip, so that a large turn stays about its own axis
        return np.concatenate([dp, dr, [grip]])

    def _toward_home(self, pos: np.ndarray) -> np.ndarray:
        """Towards the hand's home (in front of the robot, 20 cm above the table), never lower."""
        return np.array([self.home[0], self.home[1], max(self.home[2], pos[2])])

    def _far_from_home(self, pos: np.ndarray) -> bool:
        return bool(np.linalg.norm(pos[:2] - self.home[:2]) > 0.08)

    def _obj(self, priv: dict[str, Any], name: str) -> tuple[np.ndarray, np.ndarray]:
        p = np.asarray(priv[name], dtype=np.float64)
        return p[:3], quat_to_mat(p[3:])

    def _enter(self, phase: str) -> None:
        self.phase = phase
        self.phase_steps = 0

    def _plan_grasp(self, priv: dict[str, Any], subject: str) -> None:
        info = self.task.objects[subject]  # type: ignore[union-attr]
        c, r = self._obj(priv, subject)
        g = info["grasp"]
        bottom = c[2] + info["bottom"]
        if g["kind"] == "rim":
            u_angle = self._free_rim_direction(priv, subject, c[:2], g["radius"], self._rim_preference(priv))
            u = np.array([math.cos(u_angle), math.sin(u_angle)])
            point = np.array([c[0] + g["radius"] * u[0], c[1] + g["radius"] * u[1], bottom + g["z"]])
            closing = u_angle
        elif g.get("round"):
            closing = math.atan2(self.rot[1, 0], self.rot[0, 0])  # any direction will do: keep the hand's
            point = np.array([c[0], c[1], bottom + g["z"]])
        else:
            local = r[:, g["axis"]]
            closing = math.atan2(local[1], local[0])
            point = np.array([c[0], c[1], bottom + g["z"]])
        yaw = _wrap_half_pi(closing - self.axis0)
        self.grasp = {"point": point, "yaw": yaw, "offset": point - c, "kind": g["kind"], "speed": 1.0}
        self.start_bottom = bottom

    def _free_rim_direction(self, priv: dict[str, Any], subject: str, c: np.ndarray, radius: float,
                            prefer: float = math.pi) -> float:
        """Side of the rim to pinch: facing the robot unless a neighbour sits there."""
        best, best_score = math.pi, -1e9
        for k in range(16):
            a = prefer + 2 * math.pi * k / 16
            finger = c + (radius + 0.03) * np.array([math.cos(a), math.sin(a)])
            clearance = 1.0
            for name, info in self.task.objects.items():  # type: ignore[union-attr]
                if name == subject or info["fixture"]:
                    continue
                p = np.asarray(priv[name][:2])
                clearance = min(clearance, float(np.linalg.norm(finger - p)) - info["radius"])
            score = min(clearance, 0.04) - 0.01 * abs(math.remainder(a - prefer, 2 * math.pi))
            if score > best_score:
                best, best_score = a, score
        return best

    def _target_center(self, priv: dict[str, Any], target: str, region: str) -> tuple[np.ndarray, float]:
        """World centre of the target region and the height of its floor/surface (regions of a
        moving part, such as a drawer's inside, are read in the part's current frame)."""
        parts = self.task.objects[target].get("parts", {})  # type: ignore[union-attr]
        if region in parts:
            c, r, _ = self._part_frame(priv, target, region)
            reg = parts[region]["regions"]["inside" if self._predicate() == "In" else "top"]
        else:
            c, r = self._obj(priv, target)
            reg = self.task.objects[target]["regions"][region]  # type: ignore[union-attr]
        center = c + r @ np.asarray(reg["center"])
        floor = center[2] - reg["half"][2]
        return center, floor

    def _predicate(self) -> str:
        return self.task.goal[self.goal_index][0]  # type: ignore[union-attr]

    def _carry_height(self, priv: dict[str, Any], subject: str, goal_xy: np.ndarray) -> float:
        """Height for the object's bottom while carried: above everything near the straight path."""
        start = np.asarray(priv[subject][:2], dtype=np.float64)
        seg = goal_xy - start
        length2 = float(seg @ seg) or 1e-9
        reach = self.task.objects[subject]["radius"]  # type: ignore[index]
        top = float(priv[subject][2]) + self.task.objects[subject]["bottom"]  # type: ignore[index]
        _, _, target, region = self.task.goal[self.goal_index]  # type: ignore[union-attr]
        into_part = region in self.task.objects[target].get("parts", {})  # type: ignore[union-attr]
        part_top = -np.inf
        if into_part:  # a drawer pulled out of its cabinet: clear the drawer's walls, not the cabinet
            center, floor = self._target_center(priv, target, region)
            part_top = 2 * center[2] - floor + 0.05  # (the region reaches 2 cm above the walls already)
        for name, info in self.task.objects.items():  # type: ignore[union-attr]
            if name == subject or (into_part and name == target):
                continue
            p = np.asarray(priv[name][:2], dtype=np.float64)
            s = min(1.0, max(0.0, float((p - start) @ seg) / length2))
            if np.linalg.norm(start + s * seg - p) < info["radius"] + reach + 0.02:
                top = max(top, float(priv[name][2]) + info["top"])
        return max(top + self.carry_clearance, part_top)

    def _step_goal(self, priv: dict[str, Any], pos: np.ndarray) -> tuple[np.ndarray, float | np.ndarray, float]:
        pred, subject, target, region = self.task.goal[self.goal_index]  # type: ignore[union-attr]
        info = self.task.objects[subject]  # type: ignore[union-attr]
        if info["grasp"] is None:
            return self._step_push(priv, pos)
        c, _ = self._obj(priv, subject)
        bottom = c[2] + info["bottom"]
        self.phase_steps += 1
        if self.phase == "approach" and self.phase_steps == 1:
            self._plan_grasp(priv, subject)
            if self.task.action_dim == 12:
                self.grasp["inside"] = self._enclosing(priv, subject)
        g = self.grasp
        if self.phase == "approach":
            g["point"] = c + g["offset"]  # follow the object if something nudged it
        point, yaw = g["point"], g["yaw"]
        if g.get("inside") and (self.phase in ("approach", "slide_in", "pull_out") or self.phase.startswith("nudge")):
            return self._step_inside_pick(priv, pos, subject, point, yaw)
        # above the grasp, and with the fingertips clear of the object's top (tall bottles)
        hover = point + np.array([0, 0, max(0.09, c[2] + info["top"] + 0.04 - point[2])])
        # rims are pinched with a half-open hand (close for 3 steps, then hold) so the outer finger
        # fits between a bowl and the wall of a drawer; bodies are approached fully open
        open_grip = (CLOSE if self.phase_steps <= 3 else HOLD) if g["kind"] == "rim" else OPEN
        if self.phase == "approach":
            g["speed"] = 1.0
            if self.phase_steps <= 45 and _angle(rot_z(yaw) @ self.r0 @ self.rot.T) > 0.6:
                # a big turn (from a drawer's horizontal grasp, say): first back to the arm's home,
                # where the wrist turns freely, then turn, then go
                if self._far_from_home(pos):
                    return self._toward_home(pos), self.rot, open_grip
                return pos, rot_z(yaw) @ self.r0, open_grip
            aligned = _angle(rot_z(yaw) @ self.r0 @ self.rot.T) < 0.08
            if ((np.linalg.norm(hover[:2] - pos[:2]) < 0.006 and abs(hover[2] - pos[2]) < 0.015 and aligned)
                    or self.phase_steps > 110):  # time for the turn at home and the way back
                self._enter("descend")
            if np.linalg.norm(hover[:2] - pos[:2]) > 0.03:
                # travel at (at least) the current height; drop only once above the grasp, so the
                # fingers never sweep through tall neighbours on the way
                hover = np.array([hover[0], hover[1], max(hover[2], pos[2])])
            return hover, yaw, open_grip
        if self.phase == "descend":
            g["speed"] = 0.5
            if np.linalg.norm(point - pos) < 0.006 or self.phase_steps > 40:
                self._enter("close")
            return point, yaw, HOLD if g["kind"] == "rim" else OPEN  # keep the half-open hand
        if self.phase == "close":
            if self.phase_steps >= 8:
                self._enter("lift")
                center, floor = self._target_center(priv, target, region)
                self.carry_z = self._carry_height(priv, subject, center[:2])
                if self._enclosed(target, region):  # enter from the front: carry just above the floor
                    self.carry_z = max(floor + 0.02, self.start_bottom + 0.025)
                if g.get("inside"):  # (kitchens) out of the cavity first, low, the way the hand came in
                    self._enter("pull_out")
                    self.carry_z = max(floor, self.start_bottom) + 0.05  # then low round the fixture
            return point, yaw, CLOSE
        if self.phase == "lift":
            g["speed"] = 1.0
            lift_target = np.array([pos[0], pos[1], pos[2] + (self.carry_z - bottom)])
            if self.phase_steps > 6 and bottom < self.start_bottom + 0.015:
                self._enter("regrasp")  # the object did not come up: open and try again
            elif bottom > self.carry_z - 0.02 or self.phase_steps > 40:
                self._enter("carry")
            return lift_target, yaw, CLOSE
        if self.phase == "regrasp":
            if self.phase_steps > 8:
                self._enter("approach")
            return pos + np.array([0, 0, 0.03]), yaw, OPEN
        center, floor = self._target_center(priv, target, region)
        center = self._goal_spot(priv, subject, target, region, center)
        yaw = self._aligned_yaw(priv, subject, target, region, yaw)
        if self._enclosed(target, region) and self.phase in ("carry", "insert", "withdraw"):
            return self._step_front_entry(priv, pos, c, bottom, target, center, yaw)
        if self.phase == "carry":
            g["speed"] = 1.0
            err = center[:2] - c[:2]
            if g.get("inside"):  # (kitchens) out of a cavity: across in front of the fixture, then in
                fr = self._obj(priv, g["inside"][0])[1]
                across = float(err @ fr[:2, 1]) * fr[:2, 1]
                if np.linalg.norm(across) > 0.02 and self.phase_steps <= 80:
                    err = across
            goal = pos + np.array([err[0], err[1], self.carry_z - bottom])
            if ((np.linalg.norm(center[:2] - c[:2]) < 0.012 and self._yaw_reached(priv, subject))
                    or self.phase_steps > (140 if g.get("inside") else 60)):
                self._enter("lower")
            return goal, yaw, CLOSE
        if self.phase == "lower":
            g["speed"] = 0.5
            err = center[:2] - c[:2]
            release_bottom = floor + (0.012 if pred == "On" else 0.02)
            goal = pos + np.array([err[0], err[1], release_bottom - bottom])
            if "yaw_want" in g and np.linalg.norm(err) > 0.006:
                goal[2] = pos[2]  # a tight slot: line up over it before going down
            if bottom < release_bottom + 0.006 or self.phase_steps > 50:
                self._enter("release")
            return goal, yaw, CLOSE
        if self.phase == "release":
            if self.phase_steps >= 6:
                self._enter("withdraw" if self._enclosed(target, region) else "retreat")
                if self.phase == "withdraw":
                    return self._step_front_entry(priv, pos, c, bottom, target, center, yaw)
            return pos, yaw, OPEN
        if self.phase == "retreat":
            g["speed"] = 1.0
            if self.phase_steps >= 10:
                self.goal_index += 1
                self._enter("approach")
            return pos + np.array([0, 0, 0.05]), yaw, OPEN
        raise AssertionError(f"unknown phase {self.phase}")


    # ------------------------------------------------------------------ pushing
    def _step_push(self, priv: dict[str, Any], pos: np.ndarray) -> tuple[np.ndarray, float, float]:
        """Objects without a grasp (a plate) are pushed along the table: the closed fingers go down
        behind the object, on the line from the target through its centre, and drive it there,
        re-aiming as it goes; when it drifts off the line the hand lifts and sets up again."""
        _, subject, target, region = self.task.goal[self.goal_index]  # type: ignore[union-attr]
        info = self.task.objects[subject]  # type: ignore[union-attr]
        c, _ = self._obj(priv, subject)
        goal, _ = self._target_center(priv, target, region)
        d = goal[:2] - c[:2]
        dist = float(np.linalg.norm(d))
        u = d / max(dist, 1e-9)
        yaw = _wrap_half_pi(math.atan2(u[1], u[0]) + math.pi / 2 - self.axis0)  # fingers side by side across u
        reach = info["radius"]
        z_push = c[2] + 0.002
        z_safe = c[2] - info["bottom"] + info["top"] + 0.06
        behind = np.array([*(c[:2] - (reach + 0.03) * u), z_push])
        self.phase_steps += 1
        if self.phase == "approach":
            self.grasp["speed"] = 1.0
            above = np.array([behind[0], behind[1], max(z_safe, min(pos[2], z_safe + 0.1))])
            if np.linalg.norm(above[:2] - pos[:2]) < 0.01 or self.phase_steps > 60:
                self._enter("push_down")
            return above, yaw, CLOSE
        if self.phase == "push_down":
            self.grasp["speed"] = 0.6
            if abs(pos[2] - z_push) < 0.006 or self.phase_steps > 30:
                self._enter("push")
            return behind, yaw, CLOSE
        if self.phase == "push":
            # the hand's offset across the pushing line; too far off and the object would turn away
            rel = pos[:2] - c[:2]
            across = abs(rel[0] * u[1] - rel[1] * u[0])
            if dist < 0.015 or self.phase_steps > 150:
                self._enter("retreat")
                return pos, yaw, CLOSE
            if self.phase_steps == 1 or dist < self.grasp["best"] - 0.003:
                self.grasp["best"], self.grasp["best_step"] = dist, self.phase_steps
            stuck = self.phase_steps - self.grasp["best_step"] > 25
            if across > 0.03 or rel @ u > -reach + 0.01 or stuck:
                self._enter("approach")
                return pos + np.array([0.0, 0.0, 0.04]), yaw, CLOSE
            self.grasp["speed"] = 0.25 if dist < 0.05 else 0.5
            ahead = c[:2] - (reach + 0.005) * u + min(dist, 0.04) * u
            return np.array([ahead[0], ahead[1], z_push]), yaw, CLOSE
        if self.phase == "retreat":
            self.grasp["speed"] = 1.0
            if self.phase_steps >= 10:
                self.goal_index += 1
                self._enter("approach")
            return np.array([pos[0], pos[1], z_safe]) - np.array([*(0.02 * u), 0.0]), yaw, OPEN
        raise AssertionError(f"unknown phase {self.phase}")

    # ------------------------------------------------------------------ joint skills
    def _part_frame(self, priv: dict[str, Any], fixture: str, part: str) -> tuple[np.ndarray, np.ndarray, float]:
        p = np.asarray(priv[f"{fixture}.{part}"], dtype=np.float64)
        return p[:3], quat_to_mat(p[3:7]), float(p[7])

    def _step_joint(self, priv: dict[str, Any], pos: np.ndarray, rot: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, float]:
        """Drawers: take the handle from the front and pull/push along the slide. Knobs: take the
        knob's bar from above and turn the wrist about the hinge."""
        pred, fixture, _, part = self.task.goal[self.goal_index]  # type: ignore[union-attr]
        spec = self.task.objects[fixture]["parts"][part]  # type: ignore[index]
        ppos, prot, q = self._part_frame(priv, fixture, part)
        opened, closed = spec["opened"], spec["closed"]
        openness = (q - closed) / (opened - closed)
        sign, stop = JOINT_SKILLS[pred]
        handle = ppos + prot @ np.asarray(spec["handle"])
        fixture_rot = quat_to_mat(np.asarray(priv[fixture][3:7], dtype=np.float64))
        if spec["joint"] == "hinge" and math.hypot(spec["handle"][0], spec["handle"][1]) > 0.05:
            return self._step_door(priv, pos, rot, fixture, part, openness)
        bottom = float(priv[fixture][2]) + self.task.objects[fixture]["bottom"]  # type: ignore[index]
        if spec["joint"] == "slide" and pred == "Close" and handle[2] - bottom < 0.10:
            return self._step_push_shut(pos, rot, handle, fixture_rot @ np.asarray(spec["axis"]), openness)
        self.phase_steps += 1
        done = openness >= stop if sign > 0 else openness <= stop
        if spec["joint"] == "slide":
            u = fixture_rot @ np.asarray(spec["axis"])  # the direction the part opens
            # hand pointing into the fixture (-u), fingers closing vertically across the bar
            z_h = -u / np.linalg.norm(u)
            x_h = np.array([0.0, 0.0, 1.0])
            r_des = np.column_stack([x_h, np.cross(z_h, x_h), z_h])
            pre = handle + 0.10 * u
        else:
            axis = fixture_rot @ np.asarray(spec["axis"])
            bar = prot[:, spec["handle_axis"]]
            closing = math.atan2(bar[1], bar[0]) + math.pi / 2  # fingers close across the bar
            if self.phase in ("approach", "reach", "grip"):
                self.knob_yaw = _wrap_half_pi(closing - self.axis0)
            r_des = rot_z(self.knob_yaw) @ self.r0
            pre = handle + np.array([0.0, 0.0, 0.08])
        if self.phase == "approach":
            self.grasp["speed"] = 1.0
            if not done and self.phase_steps <= 45 and _angle(r_des @ rot.T) > 0.6:  # see _step_goal
                return (self._toward_home(pos), rot, OPEN) if self._far_from_home(pos) else (pos, r_des, OPEN)
            if done:
                self._enter("retreat_joint")
            elif np.linalg.norm(pre - pos) < 0.02 or self.phase_steps > 80:
                self._enter("reach")
            return pre, r_des, OPEN
        if self.phase == "reach":
            self.grasp["speed"] = 0.6
            err = handle - pos
            if spec["joint"] == "slide":  # an offset along the bar does not matter for the grasp
                bar = prot[:, spec["handle_axis"]]
                err = err - (err @ bar) * bar * (abs(err @ bar) < 0.025)
            if np.linalg.norm(err) < 0.006 or self.phase_steps > 40:
                self._enter("grip")
            return handle, r_des, OPEN
        if self.phase == "grip":
            if self.phase_steps >= 8:
                self._enter("move")
            return handle, r_des, CLOSE
        if self.phase == "move":
            self.grasp["speed"] = 0.5
            if done or self.phase_steps > 120:
                self._enter("release_joint")
            if spec["joint"] == "slide":
                return handle + sign * 0.04 * u, r_des, CLOSE
            self.knob_yaw += sign * 0.08 * (1 if axis[2] > 0 else -1)
            return handle, rot_z(self.knob_yaw) @ self.r0, CLOSE
        if self.phase == "release_joint":
            if self.phase_steps >= 4:
                self._enter("retreat_joint")
            return pos, rot, OPEN
        if self.phase == "retreat_joint":
            if self.phase_steps >= (16 if spec["joint"] == "slide" else 10):
                self.goal_index += 1
                self._enter("approach")
            # back off the handle, then (drawers) rise above the drawer front so that the next
            # motion cannot catch it
            away = (0.07 * u + (0.1 if self.phase_steps > 5 else 0.0) * np.array([0.0, 0.0, 1.0])
                    if spec["joint"] == "slide" else np.array([0.0, 0.0, 0.06]))
            return handle + away, rot, OPEN
        raise AssertionError(f"unknown phase {self.phase}")

    # ------------------------------------------------------------------ Long suite: shared regions, alignment,
    # front entry into enclosed regions, doors
    def _rim_preference(self, priv: dict[str, Any]) -> float:
        """Preferred rim side to pinch (world angle from the centre): facing the robot (pi), but across
        a drawer's slide when the object goes into a drawer with drawers above it, so the hand (long
        along the pinch) stays clear of the drawer fronts above."""
        _, _, target, region = self.task.goal[self.goal_index]  # type: ignore[union-attr]
        part = self.task.objects[target].get("parts", {}).get(region) if target else None  # type: ignore[union-attr]
        if part is None or part["joint"] != "slide" or not self._part_below_another(target, region):
            return math.pi
        u = self._obj(priv, target)[1] @ np.asarray(part["axis"])
        a = math.atan2(u[1], u[0]) - math.pi / 2
        away = np.asarray(priv[self.task.goal[self.goal_index][1]][:2]) - np.asarray(priv[target][:2])  # type: ignore[union-attr]
        return a if math.cos(a) * away[0] + math.sin(a) * away[1] >= 0 else a + math.pi  # the side away from the drawer

    def _part_below_another(self, fixture: str, part: str) -> bool:
        """``part`` is a moving part of ``fixture`` with another part above it (a lower drawer)."""
        parts = self.task.objects[fixture].get("parts", {})  # type: ignore[union-attr]
        if part not in parts:
            return False
        z = parts[part]["pos"][2]
        return any(q["pos"][2] > z + 0.02 for name, q in parts.items() if name != part)

    def _region_frame(self, priv: dict[str, Any], target: str, region: str) -> tuple[np.ndarray, dict[str, Any]]:
        """Rotation of the frame a target region is expressed in, and the region's description."""
        parts = self.task.objects[target].get("parts", {})  # type: ignore[union-attr]
        if region in parts:
            _, r, _ = self._part_frame(priv, target, region)
            return r, parts[region]["regions"]["inside" if self._predicate() == "In" else "top"]
        return self._obj(priv, target)[1], self.task.objects[target]["regions"][region]  # type: ignore[union-attr]

    def _goal_spot(self, priv: dict[str, Any], subject: str, target: str, region: str,
                   center: np.ndarray) -> np.ndarray:
        """Where in the region the subject goes (world). A region named by several goals of the task
        is cut into that many slots along its long side; the slot (or, for a region of one goal, the
        spot near the centre) farthest from the objects already in the region is taken. Chosen once
        per goal, in the region's frame, so it follows a moving part."""
        r, reg = self._region_frame(priv, target, region)
        key = f"spot{self.goal_index}"
        if key not in self.grasp:
            half = np.asarray(reg["half"][:2])
            r_s = self.task.objects[subject]["radius"]  # type: ignore[index]
            shared = sum(1 for g in self.task.goal if g[2] == target and g[3] == region)  # type: ignore[union-attr]
            if shared > 1:
                long = 0 if half[0] >= half[1] else 1
                cands = []
                for k in range(shared):
                    v = np.zeros(2)
                    v[long] = -half[long] + half[long] * (2 * k + 1) / shared
                    cands.append(v)
            else:
                room = np.maximum(half - r_s, 0.0)
                cands = [np.array([fx * room[0], fy * room[1]]) for fx in np.linspace(-1, 1, 7)
                         for fy in np.linspace(-1, 1, 7)]
            if self._part_below_another(target, region):
                # a drawer pulled out: only the part in front of the carcass (and of the handles of the
                # drawers above, 4 cm out) is open from above
                fpos, fr = self._obj(priv, target)
                front = fpos[:2] - fr[:2, 0] * self.task.objects[target]["half_size"][0]  # type: ignore[index]
                outside = [v for v in cands
                           if float((front - (center[:2] + (r @ np.array([v[0], v[1], 0.0]))[:2])) @ fr[:2, 0])
                           >= r_s + 0.05]
                cands = outside or cands
            others = []
            for name, info in self.task.objects.items():  # type: ignore[union-attr]
                if name in (subject, target) or info["fixture"]:
                    continue
                rel = r.T @ (np.asarray(priv[name][:3]) - center)
                if np.all(np.abs(rel[:2]) <= half + info["radius"]) and abs(rel[2]) < 0.15:
                    others.append((rel[:2], info["radius"]))

            def score(v: np.ndarray) -> float:
                clear = min((float(np.linalg.norm(v - o)) - ro - r_s for o, ro in others), default=1.0)
                return min(clear, 0.03) - 0.1 * float(np.linalg.norm(v))

            if self._enclosed(target, region):  # just far enough in for the door to close in front of it
                cands = [np.array([min(-half[0] + r_s + 0.03, 0.0), v[1]]) for v in cands]
            best = max(cands, key=score)
            self.grasp[key] = np.array([best[0], best[1], 0.0])
        return center + r @ self.grasp[key]

    def _aligned_yaw(self, priv: dict[str, Any], subject: str, target: str, region: str, yaw: float) -> float:
        """Hand yaw for carrying: unchanged, unless the subject fits the region in one orientation only
        (an upright book and a narrow caddy slot): then turned so the object lines up with the region."""
        if "yaw_aligned" in self.grasp:
            return self.grasp["yaw_aligned"]
        r, reg = self._region_frame(priv, target, region)
        info = self.task.objects[subject]  # type: ignore[index]
        ox, oy = info["half_size"][0], info["half_size"][1]
        hx, hy = reg["half"][0], reg["half"][1]
        if (min(hx, hy) >= max(ox, oy) or self.phase not in ("carry", "insert")
                or (info["grasp"] or {}).get("kind") == "rim"):  # a bowl held by its rim would swing round
            return yaw
        region_yaw = math.atan2(r[1, 0], r[0, 0])
        want = region_yaw if (ox <= hx and oy <= hy) else region_yaw + math.pi / 2
        _, ro = self._obj(priv, subject)
        delta = _wrap_half_pi(want - math.atan2(ro[1, 0], ro[0, 0]))
        self.grasp["yaw_aligned"] = yaw + delta
        self.grasp["yaw_want"] = want
        return yaw + delta

    def _yaw_reached(self, priv: dict[str, Any], subject: str) -> bool:
        """The carried object lines up with the region (when :meth:`_aligned_yaw` turned it)."""
        if "yaw_want" not in self.grasp:
            return True
        _, ro = self._obj(priv, subject)
        return abs(_wrap_half_pi(self.grasp["yaw_want"] - math.atan2(ro[1, 0], ro[0, 0]))) < 0.06

    def _enclosed(self, target: str, region: str) -> bool:
        """A fixture's own region with a roof above it (a microwave's cavity): entered from the front (-x)."""
        info = self.task.objects[target]  # type: ignore[index]
        reg = info["regions"].get(region)
        if self.task.action_dim == 12 and info["fixture"] and reg is not None and not reg.get("table"):
            if reg["half"][2] == 0:  # (kitchens) a spot with the fixture reaching far above it (a coffee
                return reg["center"][2] + 0.15 < info["top"]  # machine's spout arm): from the front
            if "top" not in info["regions"]:
                return False  # no roof: a sink's bounding box reaches up only for its faucet
        if not info["fixture"] or reg is None or reg["half"][2] == 0:
            return False
        return reg["center"][2] + reg["half"][2] < info["top"] - 0.005

    def _step_front_entry(self, priv: dict[str, Any], pos: np.ndarray, c: np.ndarray, bottom: float,
                          target: str, center: np.ndarray, yaw: float) -> tuple[np.ndarray, float, float]:
        """Carry the object low in front of the opening, slide it in along the fixture's +x, (lower and
        release in the usual phases), then withdraw the open hand the same way before rising."""
        tpos, tr = self._obj(priv, target)
        reg = self.task.objects[target]["regions"][self.task.goal[self.goal_index][3]]  # type: ignore[index]
        front = tpos + tr @ (np.asarray(reg["center"]) - np.array([reg["half"][0], 0.0, 0.0]))
        ux = tr[:, 0]
        r_s = self.task.objects[self.task.goal[self.goal_index][1]]["radius"]  # type: ignore[index]
        if self.phase == "withdraw":
            self.grasp["speed"] = 0.8
            out = front - (0.12 + r_s) * ux
            if float((pos - front) @ ux) < -0.1 or self.phase_steps > 60:
                self._enter("retreat")
            return np.array([out[0], out[1], pos[2]]), yaw, OPEN
        spot = center
        entry = front + float((spot - front) @ tr[:, 1]) * tr[:, 1] - (r_s + 0.06) * ux
        self.grasp["speed"] = 1.0 if self.phase == "carry" else 0.5
        aim = entry if self.phase == "carry" else spot
        if (self.task.action_dim == 12 and self.phase == "carry"
                and float((c - front) @ ux) > -(r_s + 0.04) and abs(float((c - entry) @ tr[:, 1])) > 0.03):
            # (kitchens) the object starts beside the opening (a counter patch next to a cabinet): out in
            # front of it first, then across, so the hand's ends stay clear of the fixture's side walls
            aim = c + float((entry - c) @ ux) * ux
            if abs(float((c - aim) @ ux)) < 0.02:
                aim = entry
        err = aim[:2] - c[:2]
        goal = pos + np.array([err[0], err[1], self.carry_z - bottom])
        if self.phase == "carry" and (np.linalg.norm(err) < 0.015 or self.phase_steps > 80):
            self._enter("insert")
        elif self.phase == "insert" and (np.linalg.norm(err) < 0.012 or self.phase_steps > 60):
            self._enter("lower")
        return goal, yaw, CLOSE

    def _step_push_shut(self, pos: np.ndarray, rot: np.ndarray, handle: np.ndarray, u: np.ndarray,
                        openness: float) -> tuple[np.ndarray, np.ndarray, float]:
        """Push a low drawer shut (too close to the table for the level handle grasp, whose fingers
        close vertically): the closed hand points down in front of the handle bar and pushes it along
        the slide until the drawer is shut (the bar must stand out further than anything above it)."""
        u = u / np.linalg.norm(u)
        yaw = _wrap_half_pi(math.atan2(u[0], -u[1]) - self.axis0)  # fingers side by side along the bar
        r_des = rot_z(yaw) @ self.r0
        self.phase_steps += 1
        front = handle + 0.06 * u
        if self.phase == "approach":
            self.grasp["speed"] = 1.0
            goal = np.array([front[0], front[1], max(handle[2] + 0.12, pos[2])])
            if np.linalg.norm(goal[:2] - pos[:2]) < 0.015 or self.phase_steps > 80:
                self._enter("reach")
            return goal, r_des, CLOSE
        if self.phase == "reach":
            self.grasp["speed"] = 0.6
            goal = np.array([front[0], front[1], handle[2] + 0.002])
            if abs(pos[2] - goal[2]) < 0.008 or self.phase_steps > 60:
                self._enter("move")
            return goal, r_des, CLOSE
        if self.phase == "move":
            self.grasp["speed"] = 0.5
            goal = handle - 0.05 * u
            goal[2] = handle[2] + 0.002
            if openness <= JOINT_SKILLS["Close"][1] or self.phase_steps > 120:
                self._enter("retreat_joint")
            return goal, r_des, CLOSE
        if self.phase == "retreat_joint":
            if self.phase_steps >= 10:
                self.goal_index += 1
                self._enter("approach")
            return pos + 0.03 * u + np.array([0, 0, 0.03]), r_des, CLOSE
        raise AssertionError(f"unknown phase {self.phase}")

    def _step_door(self, priv: dict[str, Any], pos: np.ndarray, rot: np.ndarray, fixture: str, part: str,
                   openness: float) -> tuple[np.ndarray, np.ndarray, float]:
        """Close a door on a vertical hinge by pushing its outer face near the free edge along the closing
        arc: rise above the door, come down beside its outer face (fingertips just below its top edge,
        so hand and arm stay above the door), then keep the hand a little ahead of the door on the arc
        (closed loop on the door angle) until it is shut; back away along the face normal."""
        pred = self._predicate()
        if pred != "Close":
            raise ValueError(f"the scripted expert can only close doors, not {pred} ({fixture}.{part})")
        spec = self.task.objects[fixture]["parts"][part]  # type: ignore[index]
        hinge, _, q = self._part_frame(priv, fixture, part)
        fr = quat_to_mat(np.asarray(priv[fixture][3:7], dtype=np.float64))
        s = 1.0 if (fr @ np.asarray(spec["axis"]))[2] > 0 else -1.0
        radius = 0.75 * abs(spec["handle"][1])
        top = float(priv[fixture][2]) + self.task.objects[fixture]["top"]  # type: ignore[index]
        push_z = top - 0.045  # fingertips just below the door's top edge: hand and arm stay above the door

        side = 1.0 if spec["handle"][1] > 0 else -1.0  # the door runs along the part's +y or -y

        def door(angle: float) -> tuple[np.ndarray, np.ndarray]:
            rr = fr @ rot_z(s * angle)
            return side * rr[:, 1], -rr[:, 0]  # along the door from the hinge, outer normal

        d, n = door(q - spec["closed"])
        want = math.atan2(d[1], d[0]) - self.axis0
        prev = want if self.phase == "approach" else self.door_yaw
        self.door_yaw = prev + _wrap_half_pi(want - prev)
        r_des = rot_z(self.door_yaw) @ self.r0
        self.phase_steps += 1
        beside = hinge + radius * d + 0.09 * n
        if self.phase == "approach":
            self.grasp["speed"] = 1.0
            if pos[2] > top + 0.04 or self.phase_steps > 40:
                self._enter("over")
            return np.array([pos[0], pos[1], top + 0.07]), r_des, CLOSE
        if self.phase == "over":
            goal = np.array([beside[0], beside[1], top + 0.07])
            if np.linalg.norm(goal[:2] - pos[:2]) < 0.02 or self.phase_steps > 80:
                self._enter("down")
            return goal, r_des, CLOSE
        if self.phase == "down":
            self.grasp["speed"] = 0.7
            goal = np.array([beside[0], beside[1], push_z])
            if abs(pos[2] - push_z) < 0.012 or self.phase_steps > 60:
                self._enter("push")
            return goal, r_des, CLOSE
        if self.phase == "push":
            self.grasp["speed"] = 0.5
            ahead = max(q - spec["closed"] - 0.3, -0.15)
            d2, n2 = door(ahead)
            goal = hinge + radius * d2 + 0.005 * n2
            goal[2] = push_z
            if openness <= JOINT_SKILLS["Close"][1] or self.phase_steps > 160:
                self._enter("retreat_door")
            return goal, r_des, CLOSE
        if self.phase == "retreat_door":
            if self.phase_steps >= 10:
                self.goal_index += 1
                self._enter("approach")
            return pos + 0.04 * n + np.array([0, 0, 0.02]), r_des, CLOSE
        raise AssertionError(f"unknown phase {self.phase}")

