"""Kitchen skills of the scripted expert (RoboCasa-style fixtures, the 12-D PandaOmron action).

Only kitchen goals reach these (see :meth:`KitchenSkills._kitchen_joint`); the LIBERO table
suites keep the skills of :mod:`gdbench.policies.scripted`. Every skill is a closed loop on the
privileged state and moves the hand only: the simulator's joints move because the hand pushes or
pulls them.

* push buttons (a microwave's start/stop, a coffee machine's button): the closed fingers come in
  front of (or above) the button and press it along its axis until the appliance's latched
  ``power`` part shows the wanted state;
* a lever on a horizontal hinge (the faucet handle): pinched from above across its width and
  carried up (on) or down (off) along its arc;
* a spout on a vertical hinge: the closed fingers push the arm's side along its arc;
* hinged doors, opened: the handle bar is pinched from above and pulled out along the arc until
  the door stands open far enough for the hand to reach behind it; then the door's inner face is
  pushed round to (nearly) fully open.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gdbench.geometry import quat_to_mat, rot_z
from gdbench.geometry import rotation_angle as _angle
from gdbench.geometry import wrap_half_pi as _wrap_half_pi

OPEN, CLOSE, HOLD = -1.0, 1.0, 0.0  # gripper commands (the table expert uses the same)


def _rotate(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """``v`` turned by ``angle`` about the unit ``axis`` (Rodrigues)."""
    c, s = math.cos(angle), math.sin(angle)
    return v * c + np.cross(axis, v) * s + axis * float(axis @ v) * (1.0 - c)


def _rot_axis(axis: np.ndarray, angle: float) -> np.ndarray:
    """The rotation matrix of ``angle`` about ``axis``."""
    axis = axis / np.linalg.norm(axis)
    return np.column_stack([_rotate(e, axis, angle) for e in np.eye(3)])


class KitchenSkills:
    """Mixin of :class:`~gdbench.policies.scripted.ScriptedExpert` with the kitchen-only skills."""

    # ------------------------------------------------------------------ dispatch
    def _kitchen_joint(self, priv: dict[str, Any], pos: np.ndarray, rot: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, float] | None:
        """The kitchen skill for the current joint goal, or None where the table skills serve
        (drawers, stove knobs, closing doors)."""
        pred, fixture, _, part = self.task.goal[self.goal_index]
        parts = self.task.objects[fixture]["parts"]
        spec = parts[part]
        want = spec["opened"] if pred in ("Open", "TurnOn") else spec["closed"]
        buttons = [n for n, p in parts.items()
                   if p["sets"] is not None and p["sets"][0] == part and abs(p["sets"][1] - want) < 1e-9]
        if buttons:
            return self._step_press(priv, pos, rot, fixture, buttons[0], part, pred)
        if spec["joint"] != "hinge":
            return None
        fr = quat_to_mat(np.asarray(priv[fixture][3:7], dtype=np.float64))
        axis = fr @ np.asarray(spec["axis"], dtype=np.float64)
        if abs(axis[2]) < 0.5:
            return self._step_lever(priv, pos, fixture, part, pred)
        radius = math.hypot(spec["handle"][0], spec["handle"][1])
        if radius > 0.05 and pred in ("TurnOn", "TurnOff"):
            return self._step_spout(priv, pos, fixture, part, pred)
        if radius > 0.05 and pred == "Open":
            return self._step_door_open(priv, pos, fixture, part)
        return None

    def _joint_done(self, fixture: str, part: str, pred: str, q: float, margin: float) -> bool:
        """The joint is ``margin`` past the goal's threshold (on ranges: RoboCasa's absolute ones)."""
        spec = self.task.objects[fixture]["parts"][part]
        rng = spec["on_range"]
        if rng is not None and pred in ("TurnOn", "TurnOff"):
            if pred == "TurnOn":
                return rng[0] + margin <= q <= rng[1] - margin
            return q < rng[0] - margin or q > rng[1] + margin
        x = (q - spec["closed"]) / (spec["opened"] - spec["closed"])
        thresholds = {"Open": 0.9, "Close": 0.05, "TurnOn": 0.5, "TurnOff": 0.1}
        return x >= thresholds[pred] + margin if pred in ("Open", "TurnOn") else x <= thresholds[pred] - margin

    def _next_goal(self) -> None:
        self.goal_index += 1
        self._enter("approach")

    # ------------------------------------------------------------------ picking out of a cavity
    def _enclosing(self, priv: dict[str, Any], subject: str) -> tuple[str, str] | None:
        """The fixture's enclosed region the subject stands in: a cabinet's or a microwave's inside,
        or a spot with the fixture reaching over it (a coffee machine's, under the spout arm)."""
        c = np.asarray(priv[subject][:3], dtype=np.float64)
        for name, info in self.task.objects.items():
            if not info["fixture"]:
                continue
            for region, reg in info["regions"].items():
                if not self._enclosed(name, region):
                    continue
                fpos, fr = self._obj(priv, name)
                rel = fr.T @ (c - fpos) - np.asarray(reg["center"])
                half = np.asarray(reg["half"]) + 0.01
                if reg["half"][2] == 0:  # a spot: the object stands on it
                    inside = bool(np.all(np.abs(rel[:2]) <= half[:2]) and 0.0 <= rel[2] <= 0.2)
                else:
                    inside = bool(np.all(np.abs(rel) <= half))
                if inside:
                    return name, region
        return None

    def _step_inside_pick(self, priv: dict[str, Any], pos: np.ndarray, subject: str, point: np.ndarray,
                          yaw: float) -> tuple[np.ndarray, float, float]:
        """Take an object out of a cavity with a roof (the hand and wrist would not fit above it):
        the open hand comes level with the grasp in front of the opening, slides in, closes (the
        table phases), and draws the object out low before it is lifted."""
        g = self.grasp
        fixture, region = g["inside"]
        fpos, fr = self._obj(priv, fixture)
        reg = self.task.objects[fixture]["regions"][region]
        info = self.task.objects[subject]
        ux, uy = fr[:, 0], fr[:, 1]
        center = fpos + fr @ np.asarray(reg["center"])
        front = center - reg["half"][0] * ux
        r_s = info["radius"]
        if "inside_mode" not in g:
            # fingers closing across the opening (the hand is 21 cm wide along its closing) slide in
            # level with the grasp when the object stands near the middle; otherwise (round things)
            # the fingers close along the way in and the hand comes in above the object
            closing = (rot_z(yaw) @ self.r0)[:, 0]
            room = reg["half"][1] - 0.115
            lateral = float((point - center) @ uy)
            if (info["grasp"] or {}).get("round") and abs(lateral) > room:
                yaw = g["yaw"] = _wrap_half_pi(math.atan2(ux[1], ux[0]) - self.axis0)
                g["inside_mode"] = "over"
            elif abs(float(closing @ ux)) > 0.7:
                g["inside_mode"] = "over"
            else:
                g["inside_mode"] = "slide"
                if abs(lateral) > room and info["top"] - info["bottom"] < 0.045:
                    self._enter("nudge_in")  # a low box near a side wall: pushed towards the middle first
                    g["nudge_side"] = 1.0 if lateral > 0 else -1.0
        if self.phase.startswith("nudge"):
            return self._step_nudge(priv, pos, subject, center, ux, uy, front, reg)
        over = g["inside_mode"] == "over"
        c = np.asarray(priv[subject][:3], dtype=np.float64)
        if over:
            level = max(point[2], c[2] + info["top"] + 0.028)
        else:  # the object's top passes below the palm (2.8 cm above the grip site)
            level = max(point[2], c[2] + info["top"] - 0.022)
            if self.phase == "approach":
                point = g["point"] = np.array([point[0], point[1], level])
        out = point + (float((front - point) @ ux) - (r_s + 0.10)) * ux
        r_des = rot_z(yaw) @ self.r0
        if self.phase == "approach":
            self.grasp["speed"] = 1.0
            if self.phase_steps <= 45 and _angle(r_des @ self.rot.T) > 0.6:
                return pos, yaw, OPEN  # turn the wrist first, where the hand is
            goal = np.array([out[0], out[1], level])
            if ((np.linalg.norm(goal - pos) < 0.01 and _angle(r_des @ self.rot.T) < 0.08)
                    or self.phase_steps > 120):
                self._enter("slide_in")
            return goal, yaw, OPEN
        if self.phase == "slide_in":
            self.grasp["speed"] = 0.5
            goal = np.array([point[0], point[1], level])
            if np.linalg.norm(goal - pos) < 0.008 or self.phase_steps > 70:
                self._enter("descend" if over else "close")
            return goal, yaw, OPEN
        if self.phase == "pull_out":
            self.grasp["speed"] = 0.6
            if float((pos - front) @ ux) < -(r_s + 0.05) or self.phase_steps > 70:
                self._enter("lift")
            return out + np.array([0.0, 0.0, 0.02]), yaw, CLOSE
        raise AssertionError(f"unknown phase {self.phase}")

    def _step_nudge(self, priv: dict[str, Any], pos: np.ndarray, subject: str, center: np.ndarray, ux: np.ndarray,
                    uy: np.ndarray, front: np.ndarray, reg: dict[str, Any]) -> tuple[np.ndarray, float, float]:
        """Push a low box standing near a cavity's side wall towards the middle: the closed fingers
        (closing along the way in, so the hand is narrow across) come in beside it on the wall's side,
        the hand's body above the box, push it across, and go out again; then it is taken as usual."""
        g = self.grasp
        info = self.task.objects[subject]
        c, r = self._obj(priv, subject)
        sgn = g["nudge_side"]
        half_across = abs(float(r[:, 0] @ uy)) * info["half_size"][0] + abs(float(r[:, 1] @ uy)) * info["half_size"][1]
        floor = c[2] + info["bottom"]
        level = floor + 0.02
        yaw = _wrap_half_pi(math.atan2(ux[1], ux[0]) - self.axis0)
        lateral = float((c - center) @ uy)
        beside = c + sgn * (half_across + 0.014) * uy
        depth = float((c - front) @ ux)
        out = front + float((beside - front) @ uy) * uy - 0.12 * ux
        if self.phase == "nudge_in":
            self.grasp["speed"] = 1.0
            goal = np.array([out[0], out[1], level])
            if np.linalg.norm(goal - pos) < 0.012 or self.phase_steps > 120:
                self._enter("nudge_slide")
            return goal, yaw, CLOSE
        if self.phase == "nudge_slide":
            self.grasp["speed"] = 0.5
            goal = front + depth * ux + float((beside - front) @ uy) * uy
            goal[2] = level
            if np.linalg.norm(goal - pos) < 0.01 or self.phase_steps > 60:
                self._enter("nudge_push")
            return goal, yaw, CLOSE
        if self.phase == "nudge_push":
            self.grasp["speed"] = 0.4
            want = sgn * 0.01
            if (lateral - want) * sgn < 0.005 or self.phase_steps > 80:
                self._enter("nudge_out")
            goal = pos + (want - lateral) * uy
            goal[2] = level
            return goal, yaw, CLOSE
        if self.phase == "nudge_out":
            self.grasp["speed"] = 0.7
            goal = np.array([pos[0], pos[1], level]) - float((pos - out) @ ux) * ux
            if float((pos - front) @ ux) < -0.08 or self.phase_steps > 60:
                self._enter("approach")  # planned afresh, the box now nearer the middle
            return goal, yaw, CLOSE
        raise AssertionError(f"unknown phase {self.phase}")

    # ------------------------------------------------------------------ push buttons
    def _step_press(self, priv: dict[str, Any], pos: np.ndarray, rot: np.ndarray, fixture: str, button: str,
                    target: str, pred: str) -> tuple[np.ndarray, np.ndarray, float]:
        """Press ``button`` with the closed fingers along its axis until ``target`` (the latched
        power part) is in the goal's state; then back off along the axis."""
        spec = self.task.objects[fixture]["parts"][button]
        bpos, _, _ = self._part_frame(priv, fixture, button)
        fr = quat_to_mat(np.asarray(priv[fixture][3:7], dtype=np.float64))
        u = fr @ np.asarray(spec["axis"], dtype=np.float64)
        u /= np.linalg.norm(u)
        down = u[2] < -0.7
        if down:
            r_des = self.r0
        elif bpos[2] > self.home[2] + 0.15:
            # high up and far in (a coffee machine's front above its spout arm), out of reach of a level
            # hand: from above, fingers side by side across the press, the hand pitched 35 degrees
            # towards it so that the fingertips lead (the hand's body stands 2 cm proud of the fingers)
            yaw = _wrap_half_pi(math.atan2(u[1], u[0]) + math.pi / 2 - self.axis0)
            r_des = _rot_axis(np.array([-u[1], u[0], 0.0]), -math.radians(35.0)) @ rot_z(yaw) @ self.r0
            fy = fr[:, 1]  # off the button's centre, away from the fixture's middle
            side = 1.0 if float((bpos - np.asarray(priv[fixture][:3])) @ fy) >= 0 else -1.0
            bpos = bpos + 0.03 * side * fy
        else:
            # the hand level, pointing along the press, fingers closing vertically: narrow sideways
            # (a microwave's buttons are 8 cm from its door's handle bar, a cabinet may stand 3 cm
            # beyond them); rolled so that the wrist stays inside its range on that side of the arm
            lateral = float((bpos - self.home) @ np.array([-u[1], u[0], 0.0]))
            x_h = np.array([0.0, 0.0, -1.0 if lateral >= 0 else 1.0])
            r_des = np.column_stack([x_h, np.cross(u, x_h), u])
        _, _, qt = self._part_frame(priv, fixture, target)
        done = self._joint_done(fixture, target, pred, qt, 0.0)
        pre = bpos - (0.08 if down else 0.07) * u
        self.phase_steps += 1
        if self.phase == "approach":
            self.grasp["speed"] = 1.0
            if self.phase_steps <= 40 and _angle(r_des @ rot.T) > 0.3:
                return pos, r_des, CLOSE  # turn the wrist first, where the hand is
            goal = pre.copy()
            if down and np.linalg.norm(pre[:2] - pos[:2]) > 0.03:
                goal[2] = max(pre[2] + 0.03, pos[2])  # over the appliance, never through it
            if np.linalg.norm(pre - pos) < 0.012 or self.phase_steps > 90:
                self._enter("press")
            return goal, r_des, CLOSE
        if self.phase == "press":
            self.grasp["speed"] = 0.3
            if done or self.phase_steps > 80:
                self._enter("release_press")
            return bpos + 0.015 * u, r_des, CLOSE
        if self.phase == "release_press":
            self.grasp["speed"] = 0.6
            if self.phase_steps >= 12:
                self._next_goal()
            return pre - 0.02 * u, r_des, CLOSE
        raise AssertionError(f"unknown phase {self.phase}")

    # ------------------------------------------------------------------ pushing a part round its hinge
    def _arc_push(self, pos: np.ndarray, hinge: np.ndarray, axis: np.ndarray, contact: np.ndarray, sign: float,
                  done: bool, r_des: np.ndarray, surface: float, lead: float = 0.3, stand_off: float = 0.05,
                  above: float = 0.06, max_push: int = 160, push_speed: float = 0.4) -> tuple[np.ndarray, np.ndarray, float]:
        """Push ``contact`` (a point of a part, world) round ``axis`` through ``hinge`` in the
        direction ``sign``, with the closed fingers: from above a point ``stand_off`` behind the
        contact, down to it, then keep the hand on the arc a little ahead of the part (``lead``
        rad; ``surface``: the distance from the grip site to the fingers' pushing face) until
        ``done``; back off and up."""
        rel = contact - hinge
        t = sign * np.cross(axis, rel)
        t /= max(np.linalg.norm(t), 1e-9)
        pre = contact - (stand_off + surface) * t
        self.phase_steps += 1
        if self.phase == "approach":
            self.grasp["speed"] = 1.0
            goal = pre + np.array([0.0, 0.0, above])
            if np.linalg.norm(goal[:2] - pos[:2]) > 0.03:
                goal[2] = max(goal[2], pos[2])
            if done:
                self._enter("back_off")
            elif np.linalg.norm(goal - pos) < 0.015 or self.phase_steps > 100:
                self._enter("down")
            return goal, r_des, CLOSE
        if self.phase == "down":
            self.grasp["speed"] = 0.6
            if np.linalg.norm(pre - pos) < 0.01 or self.phase_steps > 50:
                self._enter("push")
            return pre, r_des, CLOSE
        if self.phase == "push":
            self.grasp["speed"] = push_speed
            if done or self.phase_steps > max_push:
                self._enter("back_off")
            ahead = hinge + _rotate(rel, axis, sign * lead)
            return ahead - surface * t, r_des, CLOSE
        if self.phase == "back_off":
            self.grasp["speed"] = 0.6
            if self.phase_steps >= 12:
                self._next_goal()
            return pos - 0.03 * t + np.array([0.0, 0.0, 0.03]), r_des, CLOSE
        raise AssertionError(f"unknown phase {self.phase}")

    def _step_lever(self, priv: dict[str, Any], pos: np.ndarray, fixture: str, part: str, pred: str
                    ) -> tuple[np.ndarray, np.ndarray, float]:
        """A lever on a horizontal hinge (the faucet): pinched from above across its width near the
        tip (the fingers close along the hinge axis, so the lever pivots between the pads), then
        carried along its arc, up for on, down for off."""
        spec = self.task.objects[fixture]["parts"][part]
        hinge, prot, q = self._part_frame(priv, fixture, part)
        fr = quat_to_mat(np.asarray(priv[fixture][3:7], dtype=np.float64))
        axis = fr @ np.asarray(spec["axis"], dtype=np.float64)
        axis /= np.linalg.norm(axis)
        sign = 1.0 if pred == "TurnOn" else -1.0
        done = self._joint_done(fixture, part, pred, q, 0.25 if sign > 0 else 0.2)
        # near the tip: a lever standing up leans towards the hand, whose palm must clear it
        rel = prot @ np.asarray(spec["handle"], dtype=np.float64)
        grip_pt = hinge + rel
        if sign < 0:
            # off: the lever stands up towards the robot, its tip at the edge of the arm's reach: pressed
            # down near the tip by the closed fingers (closing along the lever, narrow across it)
            along = math.atan2(rel[1], rel[0])
            r_push = rot_z(_wrap_half_pi(along - self.axis0)) @ self.r0
            contact = grip_pt + prot @ np.array([0.0, 0.0, 0.009])
            return self._arc_push(pos, hinge, axis, contact, -1.0, done, r_push, surface=0.014, lead=0.35,
                                  stand_off=0.0, above=0.04, push_speed=1.0)
        r_des = rot_z(_wrap_half_pi(math.atan2(axis[1], axis[0]) - self.axis0)) @ self.r0
        self.phase_steps += 1
        above = grip_pt + np.array([0.0, 0.0, 0.05])
        if self.phase == "approach":
            self.grasp["speed"] = 1.0
            if done:
                self._enter("retreat_lever")
            elif np.linalg.norm(above - pos) < 0.015 or self.phase_steps > 100:
                self._enter("reach")
            return above, r_des, OPEN
        if self.phase == "reach":
            self.grasp["speed"] = 0.5
            if np.linalg.norm(grip_pt - pos) < 0.006 or self.phase_steps > 50:
                self._enter("grip")
            return grip_pt, r_des, OPEN
        if self.phase == "grip":
            if self.phase_steps >= 8:
                self._enter("move")
            return grip_pt, r_des, CLOSE
        if self.phase == "move":
            self.grasp["speed"] = 0.4
            if done or self.phase_steps > 120:
                self._enter("release_lever")
            return hinge + _rotate(rel, axis, sign * 0.3), r_des, CLOSE
        if self.phase == "release_lever":
            if self.phase_steps >= 6:
                self._enter("retreat_lever")
            return pos, r_des, OPEN
        if self.phase == "retreat_lever":
            if self.phase_steps >= 10:
                self._next_goal()
            return pos + np.array([-0.02, 0.0, 0.06]), r_des, OPEN
        raise AssertionError(f"unknown phase {self.phase}")

    def _step_spout(self, priv: dict[str, Any], pos: np.ndarray, fixture: str, part: str, pred: str
                    ) -> tuple[np.ndarray, np.ndarray, float]:
        """A spout on a vertical hinge: the closed fingers push the arm's side round."""
        spec = self.task.objects[fixture]["parts"][part]
        hinge, prot, q = self._part_frame(priv, fixture, part)
        fr = quat_to_mat(np.asarray(priv[fixture][3:7], dtype=np.float64))
        axis = fr @ np.asarray(spec["axis"], dtype=np.float64)
        axis /= np.linalg.norm(axis)
        # on: into the on range from below its start (turned the positive way), off: back
        rng = spec["on_range"]
        sign = 1.0 if (pred == "TurnOn") == (q < rng[0]) else -1.0
        done = self._joint_done(fixture, part, pred, q, 0.25)
        arm = prot @ np.asarray(spec["handle"], dtype=np.float64)
        contact = hinge + 0.85 * arm
        along = math.atan2(arm[1], arm[0])
        r_des = rot_z(_wrap_half_pi(along - self.axis0)) @ self.r0
        return self._arc_push(pos, hinge, axis, contact, sign, done, r_des, surface=0.012 + 0.015, lead=0.3,
                              stand_off=0.03, above=0.05)

    # ------------------------------------------------------------------ opening hinged doors
    def _step_door_open(self, priv: dict[str, Any], pos: np.ndarray, fixture: str, part: str
                        ) -> tuple[np.ndarray, np.ndarray, float]:
        """Open a door on a vertical hinge: pinch the top of its handle bar from above (fingers closing
        along the door), pull it round the hinge (the hand turning with the door) until it stands
        about 50 degrees open, let go, rise over the door's top edge to its inner side and push the
        inner face near the top (the hand's body above the door) round until it is open."""
        spec = self.task.objects[fixture]["parts"][part]
        hinge, prot, q = self._part_frame(priv, fixture, part)
        fr = quat_to_mat(np.asarray(priv[fixture][3:7], dtype=np.float64))
        s = 1.0 if (fr @ np.asarray(spec["axis"], dtype=np.float64))[2] > 0 else -1.0
        zaxis = np.array([0.0, 0.0, s])
        side = 1.0 if spec["handle"][1] > 0 else -1.0
        width = abs(spec["handle"][1]) + 0.035
        top = float(priv[fixture][2]) + self.task.objects[fixture]["top"]
        angle = q - spec["closed"]

        def door(a: float) -> tuple[np.ndarray, np.ndarray]:
            rr = fr @ rot_z(s * a)
            return side * rr[:, 1], -rr[:, 0]  # along the door from the hinge, outer normal

        d, n = door(angle)
        done = self._joint_done(fixture, part, "Open", q, 0.03)
        self.phase_steps += 1
        yaw_door = math.atan2(d[1], d[0]) - self.axis0  # fingers closing along the door
        prev = self.grasp.get("door_yaw", yaw_door)
        self.grasp["door_yaw"] = prev + _wrap_half_pi(yaw_door - prev)
        r_door = rot_z(self.grasp["door_yaw"]) @ self.r0
        grip_pt = hinge + prot @ np.asarray(spec["handle"], dtype=np.float64) + np.array([0.0, 0.0, 0.05])
        # while pinching the bar, the hand leans its fingertips 14 degrees towards the door: the wrist
        # above (offset towards it) then clears the door's face
        lean = -0.25 if float(np.cross(d, [0.0, 0.0, -1.0]) @ n) > 0 else 0.25
        r_pinch = _rot_axis(d, lean) @ r_door
        if self.phase == "approach":
            self.grasp["speed"] = 1.0
            if done:
                self._enter("door_retreat")
            elif angle > 0.7:
                self._enter("door_rise")  # open far enough already: push it round
            above = grip_pt + np.array([0.0, 0.0, 0.06])
            if np.linalg.norm(above - pos) < 0.015 or self.phase_steps > 100:
                self._enter("door_reach")
            return above, r_pinch, OPEN
        if self.phase == "door_reach":
            self.grasp["speed"] = 0.5
            if np.linalg.norm(grip_pt - pos) < 0.006 or self.phase_steps > 50:
                self._enter("door_grip")
            return grip_pt, r_pinch, OPEN
        if self.phase == "door_grip":
            if self.phase_steps >= 8:
                self._enter("door_pull")
            return grip_pt, r_pinch, CLOSE
        if self.phase == "door_pull":
            self.grasp["speed"] = 0.5
            if angle > 0.9 or done or self.phase_steps > 150:
                self._enter("door_release")
            lead = 0.25
            ahead = hinge + _rotate(grip_pt - hinge, zaxis, lead)
            return ahead, rot_z(s * lead) @ r_pinch, CLOSE
        if self.phase == "door_release":
            if self.phase_steps >= 6:
                # the bar slipped out before the door came round far enough: take it again
                self._enter("door_rise" if angle > 0.35 else "approach")
            return pos, r_pinch, OPEN
        r_push = 0.6 * width
        push_z = top - 0.045
        inner = hinge + r_push * d - 0.03 * n
        if self.phase == "door_rise":  # out off the outer face, then up over the door's top edge
            self.grasp["speed"] = 1.0
            goal = np.array([pos[0], pos[1], top + 0.07]) + (0.04 * n if pos[2] < top + 0.03 else 0.0)
            if pos[2] > top + 0.05 or self.phase_steps > 40:
                self._enter("door_over")
            return goal, r_door, CLOSE
        if self.phase == "door_over":
            goal = np.array([inner[0], inner[1], top + 0.07])
            if np.linalg.norm(goal[:2] - pos[:2]) < 0.015 or self.phase_steps > 80:
                self._enter("door_down")
            return goal, r_door, CLOSE
        if self.phase == "door_down":
            self.grasp["speed"] = 0.7
            goal = np.array([inner[0], inner[1], push_z])
            if abs(pos[2] - push_z) < 0.012 or self.phase_steps > 60:
                self._enter("door_push")
            return goal, r_door, CLOSE
        if self.phase == "door_push":
            self.grasp["speed"] = 0.5
            d2, n2 = door(min(angle + 0.3, spec["limits"][1] - spec["closed"]))
            goal = hinge + r_push * d2 - 0.005 * n2
            goal[2] = push_z
            if done or self.phase_steps > 160:
                self._enter("door_retreat")
            return goal, r_door, CLOSE
        if self.phase == "door_retreat":
            if self.phase_steps >= 10:
                self.grasp.pop("door_yaw", None)
                self._next_goal()
            return pos - 0.04 * n + np.array([0.0, 0.0, 0.02]), r_door, CLOSE
        raise AssertionError(f"unknown phase {self.phase}")
