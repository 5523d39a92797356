"""Pick and place (``On`` / ``In`` goals): approach above the grasp, descend, close, lift to a
carry height that clears everything on the way, carry the object (servoing the *object's*
position, not the hand's, onto the target region), lower, release, retreat. A failed grasp (the
object did not come up) is retried. Regions with a roof are entered from the front; with kitchen
fixtures, objects standing in a cavity are taken out from the front (:mod:`.cavity`)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gdbench.geometry import rot_z, wrap_half_pi
from gdbench.geometry import rotation_angle as angle_of
from gdbench.policies.expert.cavity import inside_pick
from gdbench.policies.expert.grasp import plan_grasp
from gdbench.policies.expert.motion import CLOSE, HOLD, OPEN, Goal, Hand, Phase, Scene, Step
from gdbench.policies.expert.regions import (
    enclosed,
    enclosing,
    part_below_another,
    region_frame,
    target_center,
)


class PickPlace:
    """The pick-and-place skill; its memo (grasp, chosen spot, carry height) lasts one grasp."""

    def __init__(self, carry_clearance: float, kitchen_fixtures: bool, rim_facing_robot: bool = True) -> None:
        self.carry_clearance = carry_clearance
        self.kitchen_fixtures = kitchen_fixtures
        self.rim_facing_robot = rim_facing_robot
        self.memo: dict[str, Any] = {}
        self.carry_z = 0.0
        self.start_bottom = 0.0

    def _enclosed(self, scene: Scene, target: str, region: str) -> bool:
        return enclosed(scene.objects, target, region, self.kitchen_fixtures)

    def step(self, scene: Scene, hand: Hand, ph: Phase, goal: Goal, pos: np.ndarray) -> Step:
        pred, subject, target, region = goal.pred, goal.subject, goal.target, goal.region
        info = scene.objects[subject]
        c, _ = scene.pose(subject)
        bottom = c[2] + info["bottom"]
        ph.steps += 1
        if ph.name == "approach" and ph.steps == 1:
            self.memo, self.start_bottom = plan_grasp(scene, hand, goal, self.rim_facing_robot)
            hand.speed = 1.0
            if self.kitchen_fixtures:
                self.memo["inside"] = enclosing(scene, subject, self.kitchen_fixtures)
        g = self.memo
        if ph.name == "approach":
            g["point"] = c + g["offset"]  # follow the object if something nudged it
        point, yaw = g["point"], g["yaw"]
        if g.get("inside") and (ph.name in ("approach", "slide_in", "pull_out") or ph.name.startswith("nudge")):
            return inside_pick(scene, hand, ph, g, subject, point, yaw, pos)
        # above the grasp, and with the fingertips clear of the object's top (tall bottles)
        hover = point + np.array([0, 0, max(0.09, c[2] + info["top"] + 0.04 - point[2])])
        # rims are pinched with a half-open hand (close for 3 steps, then hold) so the outer finger
        # fits between a bowl and the wall of a drawer; bodies are approached fully open
        open_grip = (CLOSE if ph.steps <= 3 else HOLD) if g["kind"] == "rim" else OPEN
        if ph.name == "approach":
            hand.speed = 1.0
            if ph.steps <= 45 and angle_of(rot_z(yaw) @ hand.r0 @ hand.rot.T) > 0.6:
                # a big turn (from a drawer's horizontal grasp, say): first back to the arm's home,
                # where the wrist turns freely, then turn, then go
                if hand.far_from_home(pos):
                    return hand.toward_home(pos), hand.rot, open_grip
                return pos, rot_z(yaw) @ hand.r0, open_grip
            aligned = angle_of(rot_z(yaw) @ hand.r0 @ hand.rot.T) < 0.08
            if ((np.linalg.norm(hover[:2] - pos[:2]) < 0.006 and abs(hover[2] - pos[2]) < 0.015 and aligned)
                    or ph.steps > 110):  # time for the turn at home and the way back
                ph.enter("descend")
            if np.linalg.norm(hover[:2] - pos[:2]) > 0.03:
                # travel at (at least) the current height; drop only once above the grasp, so the
                # fingers never sweep through tall neighbours on the way
                hover = np.array([hover[0], hover[1], max(hover[2], pos[2])])
            return hover, yaw, open_grip
        if ph.name == "descend":
            hand.speed = 0.5
            if np.linalg.norm(point - pos) < 0.006 or ph.steps > 40:
                ph.enter("close")
            return point, yaw, HOLD if g["kind"] == "rim" else OPEN  # keep the half-open hand
        if ph.name == "close":
            if ph.steps >= 8:
                ph.enter("lift")
                center, floor = target_center(scene, target, region, pred)
                self.carry_z = self.carry_height(scene, goal, center[:2])
                if self._enclosed(scene, target, region):  # enter from the front: carry just above the floor
                    self.carry_z = max(floor + 0.02, self.start_bottom + 0.025)
                if g.get("inside"):  # (kitchens) out of the cavity first, low, the way the hand came in
                    ph.enter("pull_out")
                    self.carry_z = max(floor, self.start_bottom) + 0.05  # then low round the fixture
            return point, yaw, CLOSE
        if ph.name == "lift":
            hand.speed = 1.0
            lift_target = np.array([pos[0], pos[1], pos[2] + (self.carry_z - bottom)])
            if ph.steps > 6 and bottom < self.start_bottom + 0.015:
                ph.enter("regrasp")  # the object did not come up: open and try again
            elif bottom > self.carry_z - 0.02 or ph.steps > 40:
                ph.enter("carry")
            return lift_target, yaw, CLOSE
        if ph.name == "regrasp":
            if ph.steps > 8:
                ph.enter("approach")
            return pos + np.array([0, 0, 0.03]), yaw, OPEN
        center, floor = target_center(scene, target, region, pred)
        center = self.goal_spot(scene, goal, center)
        yaw = self.aligned_yaw(scene, ph, goal, yaw)
        if self._enclosed(scene, target, region) and ph.name in ("carry", "insert", "withdraw"):
            return self.front_entry(scene, hand, ph, goal, pos, c, bottom, center, yaw)
        if ph.name == "carry":
            hand.speed = 1.0
            err = center[:2] - c[:2]
            if g.get("inside"):  # (kitchens) out of a cavity: across in front of the fixture, then in
                fr = scene.pose(g["inside"][0])[1]
                across = float(err @ fr[:2, 1]) * fr[:2, 1]
                if np.linalg.norm(across) > 0.02 and ph.steps <= 80:
                    err = across
            goal_pos = pos + np.array([err[0], err[1], self.carry_z - bottom])
            if ((np.linalg.norm(center[:2] - c[:2]) < 0.012 and self.yaw_reached(scene, subject))
                    or ph.steps > (140 if g.get("inside") else 60)):
                ph.enter("lower")
            return goal_pos, yaw, CLOSE
        if ph.name == "lower":
            hand.speed = 0.5
            err = center[:2] - c[:2]
            release_bottom = floor + (0.012 if pred == "On" else 0.02)
            goal_pos = pos + np.array([err[0], err[1], release_bottom - bottom])
            if "yaw_want" in g and np.linalg.norm(err) > 0.006:
                goal_pos[2] = pos[2]  # a tight slot: line up over it before going down
            if bottom < release_bottom + 0.006 or ph.steps > 50:
                ph.enter("release")
            return goal_pos, yaw, CLOSE
        if ph.name == "release":
            if ph.steps >= 6:
                ph.enter("withdraw" if self._enclosed(scene, target, region) else "retreat")
                if ph.name == "withdraw":
                    return self.front_entry(scene, hand, ph, goal, pos, c, bottom, center, yaw)
            return pos, yaw, OPEN
        if ph.name == "retreat":
            hand.speed = 1.0
            if ph.steps >= 10:
                ph.next_goal()
            return pos + np.array([0, 0, 0.05]), yaw, OPEN
        raise AssertionError(f"unknown phase {ph.name}")

    def carry_height(self, scene: Scene, goal: Goal, goal_xy: np.ndarray) -> float:
        """Height for the object's bottom while carried: above everything near the straight path."""
        subject, target, region = goal.subject, goal.target, goal.region
        start = np.asarray(scene.priv[subject][:2], dtype=np.float64)
        seg = goal_xy - start
        length2 = float(seg @ seg) or 1e-9
        reach = scene.objects[subject]["radius"]
        top = float(scene.priv[subject][2]) + scene.objects[subject]["bottom"]
        into_part = region in scene.objects[target].get("parts", {})
        part_top = -np.inf
        if into_part:  # a drawer pulled out of its cabinet: clear the drawer's walls, not the cabinet
            center, floor = target_center(scene, target, region, goal.pred)
            part_top = 2 * center[2] - floor + 0.05  # (the region reaches 2 cm above the walls already)
        for name, info in scene.objects.items():
            if name == subject or (into_part and name == target):
                continue
            p = np.asarray(scene.priv[name][:2], dtype=np.float64)
            s = min(1.0, max(0.0, float((p - start) @ seg) / length2))
            if np.linalg.norm(start + s * seg - p) < info["radius"] + reach + 0.02:
                top = max(top, float(scene.priv[name][2]) + info["top"])
        return max(top + self.carry_clearance, part_top)

    def goal_spot(self, scene: Scene, goal: Goal, center: np.ndarray) -> np.ndarray:
        """Where in the region the subject goes (world). A region named by several goals of the task
        is cut into that many slots along its long side; the slot (or, for a region of one goal, the
        spot near the centre) farthest from the objects already in the region is taken. Chosen once
        per goal, in the region's frame, so it follows a moving part."""
        subject, target, region = goal.subject, goal.target, goal.region
        r, reg = region_frame(scene, target, region, goal.pred)
        key = f"spot{goal.index}"
        if key not in self.memo:
            half = np.asarray(reg["half"][:2])
            r_s = scene.objects[subject]["radius"]
            shared = sum(1 for g in goal.goals if g[2] == target and g[3] == region)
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
            if part_below_another(scene.objects, target, region):
                # a drawer pulled out: only the part in front of the carcass (and of the handles of the
                # drawers above, 4 cm out) is open from above
                fpos, fr = scene.pose(target)
                front = fpos[:2] - fr[:2, 0] * scene.objects[target]["half_size"][0]
                outside = [v for v in cands
                           if float((front - (center[:2] + (r @ np.array([v[0], v[1], 0.0]))[:2])) @ fr[:2, 0])
                           >= r_s + 0.05]
                cands = outside or cands
            others = []
            for name, info in scene.objects.items():
                if name in (subject, target) or info["fixture"]:
                    continue
                rel = r.T @ (np.asarray(scene.priv[name][:3]) - center)
                if np.all(np.abs(rel[:2]) <= half + info["radius"]) and abs(rel[2]) < 0.15:
                    others.append((rel[:2], info["radius"]))

            def score(v: np.ndarray) -> float:
                clear = min((float(np.linalg.norm(v - o)) - ro - r_s for o, ro in others), default=1.0)
                return min(clear, 0.03) - 0.1 * float(np.linalg.norm(v))

            if self._enclosed(scene, target, region):  # just far enough in for the door to close in front of it
                cands = [np.array([min(-half[0] + r_s + 0.03, 0.0), v[1]]) for v in cands]
            best = max(cands, key=score)
            self.memo[key] = np.array([best[0], best[1], 0.0])
        return center + r @ self.memo[key]

    def aligned_yaw(self, scene: Scene, ph: Phase, goal: Goal, yaw: float) -> float:
        """Hand yaw for carrying: unchanged, unless the subject fits the region in one orientation only
        (an upright book and a narrow caddy slot): then turned so the object lines up with the region."""
        if "yaw_aligned" in self.memo:
            return self.memo["yaw_aligned"]
        r, reg = region_frame(scene, goal.target, goal.region, goal.pred)
        info = scene.objects[goal.subject]
        ox, oy = info["half_size"][0], info["half_size"][1]
        hx, hy = reg["half"][0], reg["half"][1]
        if (min(hx, hy) >= max(ox, oy) or ph.name not in ("carry", "insert")
                or (info["grasp"] or {}).get("kind") == "rim"):  # a bowl held by its rim would swing round
            return yaw
        region_yaw = math.atan2(r[1, 0], r[0, 0])
        want = region_yaw if (ox <= hx and oy <= hy) else region_yaw + math.pi / 2
        _, ro = scene.pose(goal.subject)
        delta = wrap_half_pi(want - math.atan2(ro[1, 0], ro[0, 0]))
        self.memo["yaw_aligned"] = yaw + delta
        self.memo["yaw_want"] = want
        return yaw + delta

    def yaw_reached(self, scene: Scene, subject: str) -> bool:
        """The carried object lines up with the region (when :meth:`aligned_yaw` turned it)."""
        if "yaw_want" not in self.memo:
            return True
        _, ro = scene.pose(subject)
        return abs(wrap_half_pi(self.memo["yaw_want"] - math.atan2(ro[1, 0], ro[0, 0]))) < 0.06

    def front_entry(self, scene: Scene, hand: Hand, ph: Phase, goal: Goal, pos: np.ndarray, c: np.ndarray,
                    bottom: float, center: np.ndarray, yaw: float) -> Step:
        """Carry the object low in front of the opening, slide it in along the fixture's +x, (lower and
        release in the usual phases), then withdraw the open hand the same way before rising."""
        tpos, tr = scene.pose(goal.target)
        reg = scene.objects[goal.target]["regions"][goal.region]
        front = tpos + tr @ (np.asarray(reg["center"]) - np.array([reg["half"][0], 0.0, 0.0]))
        ux = tr[:, 0]
        r_s = scene.objects[goal.subject]["radius"]
        if ph.name == "withdraw":
            hand.speed = 0.8
            out = front - (0.12 + r_s) * ux
            if float((pos - front) @ ux) < -0.1 or ph.steps > 60:
                ph.enter("retreat")
            return np.array([out[0], out[1], pos[2]]), yaw, OPEN
        spot = center
        entry = front + float((spot - front) @ tr[:, 1]) * tr[:, 1] - (r_s + 0.06) * ux
        hand.speed = 1.0 if ph.name == "carry" else 0.5
        aim = entry if ph.name == "carry" else spot
        if (self.kitchen_fixtures and ph.name == "carry"
                and float((c - front) @ ux) > -(r_s + 0.04) and abs(float((c - entry) @ tr[:, 1])) > 0.03):
            # (kitchens) the object starts beside the opening (a counter patch next to a cabinet): out in
            # front of it first, then across, so the hand's ends stay clear of the fixture's side walls
            aim = c + float((entry - c) @ ux) * ux
            if abs(float((c - aim) @ ux)) < 0.02:
                aim = entry
        err = aim[:2] - c[:2]
        goal_pos = pos + np.array([err[0], err[1], self.carry_z - bottom])
        if ph.name == "carry" and (np.linalg.norm(err) < 0.015 or ph.steps > 80):
            ph.enter("insert")
        elif ph.name == "insert" and (np.linalg.norm(err) < 0.012 or ph.steps > 60):
            ph.enter("lower")
        return goal_pos, yaw, CLOSE
