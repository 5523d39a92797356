"""The robosuite scene of one task: a table, a Panda with OSC_POSE, procedural objects and fixtures.

:class:`TableScene` is the only class in gdbench that inherits from robosuite. Its
:class:`Arena` says what the task happens on: LIBERO's table with a fixed Panda (the default),
or a RoboCasa-style kitchen counter run (base cabinets, backsplash, floor, in a
:class:`KitchenStyle`) with the mobile PandaOmron, whose base joints are part of the state.
It is built once per task (a kitchen task: once per kitchen scene); trials are restored with :meth:`TableScene.restore`, which writes MuJoCo's full
integration state (``mjSTATE_INTEGRATION``: time, qpos, qvel, actuator state, warm-start
accelerations, controls, applied forces, mocap) after ``mj_resetData`` and re-seeds the
controllers' goals from it, so that the same actions reproduce the same rollout bit for bit in
any process.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from dataclasses import dataclass

import mujoco
import numpy as np
from robosuite.environments.manipulation.manipulation_env import ManipulationEnv
from robosuite.models.arenas import TableArena
from robosuite.models.tasks import ManipulationTask
from robosuite.utils.mjcf_utils import array_to_string, new_element, new_geom

from gdbench.catalogue import ObjectModel
from gdbench.catalogue.kitchen import KitchenStyle
from gdbench.sim.builder import to_mujoco_object
from gdbench.sim.predicates import TABLE

STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION
TABLE_TOP_Z = 0.8
TABLE_FULL_SIZE = (0.8, 1.0, 0.05)
RGB = tuple[float, float, float]
# the mobile base's joints (PandaOmron): forward (x), side (y), yaw, in the order of the state
BASE_JOINTS = ("mobilebase0_joint_mobile_forward", "mobilebase0_joint_mobile_side", "mobilebase0_joint_mobile_yaw")
# robot-mounted kitchen cameras (RoboCasa's names): position and look-at point in the base frame
BASE_CAMERAS = {
    "robot0_agentview_left": ((-0.25, 0.55, 1.75), (0.60, -0.12, 0.88), 60.0),
    "robot0_agentview_right": ((-0.25, -0.55, 1.75), (0.60, 0.12, 0.88), 60.0),
}


@dataclass(frozen=True)
class Arena:
    """What a scene stands on and which robot works there.

    ``robot`` is ``"Panda"`` (fixed base, OSC_POSE; the LIBERO table) or ``"PandaOmron"`` (mobile
    base + torso lift + Panda arm with robosuite's BASIC composite controller). A ``kitchen`` style
    turns the table into a counter run: top at ``top_z``, base cabinets under it, a backsplash wall
    behind it, the style's floor.
    """

    robot: str = "Panda"
    top_z: float = TABLE_TOP_Z
    full_size: tuple[float, float, float] = TABLE_FULL_SIZE
    kitchen: KitchenStyle | None = None


TABLE_ARENA = Arena()


@dataclass(frozen=True)
class SceneObject:
    """One object instance of a scene. Fixtures carry their fixed pose (table frame x, y, yaw)."""

    name: str
    model: ObjectModel
    fixed_pose: tuple[float, float, float] | None = None


def yaw_quat(yaw: float) -> np.ndarray:
    """MuJoCo (w, x, y, z) quaternion of a rotation about +z."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


# robosuite's agentview crops the table's sides (a cabinet at the edge falls out of view); gdbench's
# looks at the whole table top from the same side, a little higher and wider.
AGENTVIEW_POS = (0.58, 0.0, 1.45)
AGENTVIEW_TARGET = (-0.04, 0.0, 0.82)
AGENTVIEW_FOVY = 60.0


def _aim_camera(arena: TableArena, name: str, pos: tuple[float, float, float],
                target: tuple[float, float, float], fovy: float) -> None:
    cam = arena.worldbody.find(f"./camera[@name='{name}']")
    if cam is None:
        raise RuntimeError(f"the table arena has no camera {name!r}")
    p, t = np.asarray(pos), np.asarray(target)
    z = (p - t) / np.linalg.norm(p - t)  # MuJoCo cameras look along their -z axis
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    for attr in ("quat", "euler", "axisangle", "zaxis"):
        cam.attrib.pop(attr, None)
    cam.set("pos", array_to_string(p))
    cam.set("xyaxes", array_to_string(np.concatenate([x, y])))
    cam.set("fovy", str(fovy))


class TableScene(ManipulationEnv):
    """A Panda at a table with the given objects; physics only (gdbench renders and observes itself)."""

    def __init__(self, objects: tuple[SceneObject, ...], control_freq: int = 20, arena: Arena = TABLE_ARENA) -> None:
        self.scene_objects = objects
        self.object_index = {o.name: i for i, o in enumerate(objects)}
        self.arena = arena
        if arena.robot not in ("Panda", "PandaOmron"):
            raise ValueError(f"unknown robot {arena.robot!r}; valid: Panda, PandaOmron")
        controller = None
        if arena.robot == "PandaOmron":
            from robosuite.controllers import load_composite_controller_config

            controller = load_composite_controller_config(controller="BASIC", robot="PandaOmron")
            for part in ("left", "head", "legs"):  # parts PandaOmron does not have (robosuite would warn)
                controller["body_parts"].pop(part, None)
        super().__init__(
            robots=arena.robot,
            controller_configs=controller,
            gripper_types="default",
            initialization_noise={"magnitude": 0.0, "type": "gaussian"},
            use_camera_obs=False,
            has_renderer=False,
            has_offscreen_renderer=False,
            control_freq=control_freq,
            lite_physics=True,
            horizon=10_000_000,
            ignore_done=True,
            hard_reset=False,
            renderer="mujoco",
        )

    # ------------------------------------------------------------------ robosuite hooks
    def _load_model(self) -> None:
        super()._load_model()
        robot = self.robots[0]
        spec = self.arena
        robot.robot_model.set_base_xpos(robot.robot_model.base_xpos_offset["table"](spec.full_size[0]))
        arena = TableArena(table_full_size=spec.full_size, table_friction=(1.0, 0.005, 0.0001),
                           table_offset=(0, 0, spec.top_z), has_legs=spec.kitchen is None)
        arena.set_origin([0, 0, 0])
        _aim_camera(arena, "agentview", AGENTVIEW_POS, AGENTVIEW_TARGET, AGENTVIEW_FOVY)
        if spec.kitchen is not None:
            _furnish_kitchen(arena, spec)
        if spec.robot == "PandaOmron":
            _mount_base_cameras(robot.robot_model)
        self._mj_objects = []
        for so in self.scene_objects:
            obj = to_mujoco_object(so.name, so.model)
            if so.fixed_pose is not None:
                x, y, yaw = so.fixed_pose
                body = obj.get_obj()
                body.set("pos", array_to_string([x, y, spec.top_z - so.model.bottom]))
                body.set("quat", array_to_string(yaw_quat(yaw)))
            self._mj_objects.append(obj)
        self.model = ManipulationTask(
            mujoco_arena=arena,
            mujoco_robots=[robot.robot_model],
            mujoco_objects=self._mj_objects,
        )

    def _setup_references(self) -> None:
        super()._setup_references()
        m = self.sim.model._model
        # several contact points for cylinder/box pairs (without it a plate sinks 7 mm into the table)
        m.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_MULTICCD
        self.body_ids = np.array(
            [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, o.root_body) for o in self._mj_objects]
        )
        self.free_qpos_adr: dict[str, int] = {}
        for so, obj in zip(self.scene_objects, self._mj_objects):
            if so.fixed_pose is None:
                jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, obj.joints[0])
                self.free_qpos_adr[so.name] = int(m.jnt_qposadr[jid])
        # moving parts of fixtures: frames after the objects', joint qpos addresses
        self.part_keys: list[str] = []
        part_bodies: list[int] = []
        self.part_qpos_adr: dict[str, int] = {}
        for so, obj in zip(self.scene_objects, self._mj_objects):
            for part in so.model.parts:
                key = f"{so.name}.{part.name}"
                self.part_keys.append(key)
                part_bodies.append(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{obj.naming_prefix}{part.name}"))
                jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{obj.naming_prefix}{part.name}_joint")
                self.part_qpos_adr[key] = int(m.jnt_qposadr[jid])
        if any(b < 0 for b in part_bodies):
            raise RuntimeError(f"part bodies missing from the compiled model: {self.part_keys}")
        self.frame_ids = np.concatenate([self.body_ids, np.array(part_bodies, dtype=self.body_ids.dtype)])
        self.frame_index = {**self.object_index, **{k: len(self.body_ids) + i for i, k in enumerate(self.part_keys)}}
        # geom -> owning object index (TABLE for the table top, -1: robot, floor, world)
        owner = np.full(m.ngeom, -1, dtype=np.int64)
        root = m.body_rootid
        for i, bid in enumerate(self.body_ids):
            owner[np.isin(root[m.geom_bodyid], [bid])] = i
        table = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "table")
        if table < 0:
            raise RuntimeError("the arena has no body named 'table'")
        owner[m.geom_bodyid == table] = TABLE
        self.geom_owner = owner
        robot = self.robots[0]
        self.eef_site_id = int(robot.eef_site_id["right"])
        self.hand_body_id = _named_id(m, mujoco.mjtObj.mjOBJ_BODY, robot.robot_model.eef_name["right"], "hand body")
        self.gripper_qpos_adr = np.array(robot._ref_gripper_joint_pos_indexes["right"])
        self.base_qpos_adr = np.array([], dtype=np.int64)
        self.base_site_id = -1
        if self.arena.robot == "PandaOmron":
            jids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in BASE_JOINTS]
            if min(jids) < 0:
                raise RuntimeError(f"PandaOmron's base joints {BASE_JOINTS} are missing from the compiled model")
            self.base_qpos_adr = m.jnt_qposadr[jids].astype(np.int64)
            center = robot.robot_model.base.correct_naming("center")
            self.base_site_id = _named_id(m, mujoco.mjtObj.mjOBJ_SITE, center, "mobile base's centre site")

    def _setup_observables(self) -> OrderedDict:
        return OrderedDict()  # gdbench builds observations itself (see gdbench.sim.env)

    def reward(self, action=None) -> float:
        return 0.0

    # ------------------------------------------------------------------ physics
    @property
    def mj_model(self) -> mujoco.MjModel:
        return self.sim.model._model

    @property
    def mj_data(self) -> mujoco.MjData:
        return self.sim.data._data

    def control_step(self, action: np.ndarray) -> None:
        """Advance one control step (``control_timestep`` of physics) with the OSC/gripper controllers."""
        substeps = round(self.control_timestep / self.model_timestep)
        policy_step = True
        for _ in range(substeps):
            self.sim.step1()
            self._pre_action(action, policy_step)
            self.sim.step2()
            policy_step = False
        self.timestep += 1
        self.cur_time += self.control_timestep

    def get_state(self) -> np.ndarray:
        """MuJoCo's full integration state (float64 vector)."""
        m, d = self.mj_model, self.mj_data
        out = np.empty(mujoco.mj_stateSize(m, STATE_SPEC))
        mujoco.mj_getState(m, d, out, STATE_SPEC)
        return out

    def state_size(self) -> int:
        return int(mujoco.mj_stateSize(self.mj_model, STATE_SPEC))

    def restore(self, state: np.ndarray) -> None:
        """Reset to ``state`` (from :meth:`get_state`) and re-seed the controllers from it.

        This is robosuite's soft reset without its costly parts (reloading the controller
        configuration, rebuilding observables): ``mj_resetData`` + ``mj_setState`` restore every
        integration quantity, and the controllers' goals are re-seeded from the restored pose,
        which is all the state they carry from one control step to the next (each part
        controller's cached reference data is recomputed first, or the goals would be re-seeded from
        the previous episode's last pose).
        """
        if state.shape != (self.state_size(),):
            raise ValueError(f"state has shape {state.shape}, this scene needs ({self.state_size()},)")
        m, d = self.mj_model, self.mj_data
        mujoco.mj_resetData(m, d)
        mujoco.mj_setState(m, d, np.ascontiguousarray(state, dtype=np.float64), STATE_SPEC)
        mujoco.mj_forward(m, d)
        robot = self.robots[0]
        robot.composite_controller.update_state()
        for controller in robot.composite_controller.part_controllers.values():
            controller.update(force=True)  # reference pose, Jacobians, mass matrix of the restored state
        robot.composite_controller.reset()  # goals := the restored pose
        for arm in robot.arms:
            robot.gripper[arm].current_action = np.zeros(robot.gripper[arm].dof)
        self.timestep = 0
        self.cur_time = 0.0
        self.done = False

    def compose_state(self, poses: dict[str, tuple[np.ndarray, np.ndarray]],
                      joints: dict[str, float] | None = None, base: tuple[float, float, float] | None = None
                      ) -> np.ndarray:
        """The integration state with the robot at its home pose, free objects at ``poses`` (pos, wxyz)
        and moving parts at ``joints`` (``"fixture.part"`` -> joint position; others at 0); a mobile
        robot's base moved by ``base`` (forward, side, yaw) from where the arena puts it."""
        self.reset()
        m, d = self.mj_model, self.mj_data
        qpos = d.qpos.copy()
        mujoco.mj_resetData(m, d)
        d.qpos[:] = qpos
        if base is not None:
            if not len(self.base_qpos_adr):
                raise ValueError(f"the {self.arena.robot} has no mobile base to place")
            d.qpos[self.base_qpos_adr] = base
        for name, (pos, quat) in poses.items():
            a = self.free_qpos_adr[name]
            d.qpos[a : a + 3] = pos
            d.qpos[a + 3 : a + 7] = quat
        for key, q in (joints or {}).items():
            d.qpos[self.part_qpos_adr[key]] = q
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        return self.get_state()

    # ------------------------------------------------------------------ reading the state
    def contact_pairs(self) -> set[tuple[int, int]]:
        """Pairs (i, j), i < j, of object indices in contact; :data:`TABLE` is the table, -1 robot/world."""
        d = self.mj_data
        n = d.ncon
        if n == 0:
            return set()
        g = d.contact.geom[:n]
        a = self.geom_owner[g[:, 0]]
        b = self.geom_owner[g[:, 1]]
        lo = np.minimum(a, b)
        hi = np.maximum(a, b)
        return set(zip(lo.tolist(), hi.tolist()))

    def object_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """World positions (n, 3) and (w, x, y, z) quaternions (n, 4) of all scene objects."""
        d = self.mj_data
        return d.xpos[self.body_ids].copy(), d.xquat[self.body_ids].copy()

    def frame_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions and quaternions of every frame: the objects, then the fixtures' moving parts."""
        d = self.mj_data
        return d.xpos[self.frame_ids].copy(), d.xquat[self.frame_ids].copy()

    def eef_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Grip-site position and rotation matrix (the position is robosuite's ``robot0_eef_pos``)."""
        d = self.mj_data
        return d.site_xpos[self.eef_site_id].copy(), d.site_xmat[self.eef_site_id].reshape(3, 3).copy()

    def hand_quat(self) -> np.ndarray:
        """The hand body's (w, x, y, z) world quaternion as MuJoCo gives it (sign not canonicalised):
        what robosuite's ``robot0_eef_quat`` reads (``get_body_xquat(eef_name)``), not the grip site's."""
        return self.mj_data.xquat[self.hand_body_id].copy()

    def hand_rotation(self) -> np.ndarray:
        """The hand body's world rotation matrix (the orientation of robosuite's ``base_to_eef_quat``)."""
        return self.mj_data.xmat[self.hand_body_id].reshape(3, 3).copy()

    def base_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World position and rotation matrix of the mobile base's centre site (``mobilebase0_center``),
        the frame of robosuite's ``robot0_base_pos/quat`` and ``robot0_base_to_eef_*`` observables."""
        if self.base_site_id < 0:
            raise ValueError(f"the {self.arena.robot} has no mobile base")
        d = self.mj_data
        return d.site_xpos[self.base_site_id].copy(), d.site_xmat[self.base_site_id].reshape(3, 3).copy()

    def gripper_qpos(self) -> np.ndarray:
        return self.mj_data.qpos[self.gripper_qpos_adr].copy()


def _named_id(m: mujoco.MjModel, kind: mujoco.mjtObj, name: str, what: str) -> int:
    """The id of the model element ``name`` of type ``kind``; a RuntimeError naming it if it is absent."""
    i = int(mujoco.mj_name2id(m, kind, name))
    if i < 0:
        raise RuntimeError(f"the compiled model has no {what} named {name!r}")
    return i


def _rgba(rgb: RGB) -> str:
    return array_to_string([*rgb, 1.0])


def _furnish_kitchen(arena: TableArena, spec: Arena) -> None:
    """Turn the table arena into a kitchen counter run in ``spec.kitchen``'s style: a counter top,
    base cabinets under it down to the floor (visual: doors, handles, a toe kick), a backsplash wall
    behind it, a procedurally textured floor and plain walls. Only the counter top collides."""
    style = spec.kitchen
    assert style is not None
    hx, hy, hz = (v / 2 for v in spec.full_size)
    table = arena.worldbody.find("./body[@name='table']")
    if table is None:
        raise RuntimeError("the table arena has no body named 'table'")
    top_vis = table.find("./geom[@name='table_visual']")
    top_vis.attrib.pop("material", None)
    top_vis.set("rgba", _rgba(style.counter))
    # base cabinets: the table body sits at the top slab's centre; cabinets fill floor .. slab
    cab_h = (spec.top_z - 2 * hz) / 2
    cz = -hz - cab_h
    vis = {"conaffinity": "0", "contype": "0", "group": "1"}
    table.append(new_geom(name="kitchen_base_cabinets", type="box", size=[hx - 0.03, hy, cab_h - 0.05],
                          pos=[0.03, 0, cz + 0.05], rgba=[*style.cabinet, 1.0], **vis))
    table.append(new_geom(name="kitchen_toe_kick", type="box", size=[hx - 0.08, hy, 0.05],
                          pos=[0.08, 0, cz - cab_h + 0.05], rgba=[0.12, 0.12, 0.12, 1.0], **vis))
    n_doors = max(1, round(2 * hy / 0.5))
    w = 2 * hy / n_doors
    for k in range(n_doors):
        y = -hy + w * (k + 0.5)
        table.append(new_geom(name=f"kitchen_door_{k}", type="box", size=[0.008, w / 2 - 0.006, cab_h - 0.08],
                              pos=[-hx + 0.022, y, cz + 0.06], rgba=[*(0.9 * c for c in style.cabinet), 1.0], **vis))
        table.append(new_geom(name=f"kitchen_pull_{k}", type="box", size=[0.01, 0.05, 0.008],
                              pos=[-hx + 0.005, y, cz + cab_h - 0.06], rgba=[*style.handle, 1.0], **vis))
    # backsplash behind the counter, walls and floor in the style
    arena.worldbody.append(new_geom(name="kitchen_backsplash", type="box", size=[0.01, hy, 0.6],
                                    pos=[hx + 0.01, 0, spec.top_z + 0.6], rgba=[*style.wall, 1.0], **vis))
    for g in arena.worldbody.findall("./geom"):
        name = g.get("name", "")
        if name in ("wall_leftcorner_visual", "wall_rightcorner_visual", "wall_rear_visual"):
            arena.worldbody.remove(g)  # the table arena's corner walls would stand between a camera and the run
        elif name.startswith("wall_"):
            g.attrib.pop("material", None)
            g.set("rgba", _rgba(style.wall))
            if name == "wall_front_visual":  # the kitchen's wall, right behind the backsplash
                g.set("pos", array_to_string([hx + 0.03, 0.0, 1.5]))
    asset = arena.asset
    (c1, c2) = style.floor
    asset.append(new_element("texture", name="kitchen_floor_tex", type="2d", builtin=style.floor_builtin,
                             rgb1=array_to_string(c1), rgb2=array_to_string(c2), width="256", height="256"))
    asset.append(new_element("material", name="kitchen_floor_mat", texture="kitchen_floor_tex", texrepeat="6 6",
                             texuniform="true", reflectance="0", shininess="0", specular="0"))
    floor = arena.worldbody.find("./geom[@name='floor']")
    floor.set("material", "kitchen_floor_mat")


def _mount_base_cameras(robot_model) -> None:
    """RoboCasa's two agent views, fixed to the mobile base (they move with it)."""
    body = robot_model.worldbody.find(".//body[@name='mobilebase0_base']")
    if body is None:
        raise RuntimeError("PandaOmron's model has no body 'mobilebase0_base' to mount the agent views on")
    for name, (pos, target, fovy) in BASE_CAMERAS.items():
        p, t = np.asarray(pos), np.asarray(target)
        z = (p - t) / np.linalg.norm(p - t)
        x = np.cross([0.0, 0.0, 1.0], z)
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        body.append(new_element("camera", name=name, mode="fixed", pos=array_to_string(p),
                                xyaxes=array_to_string(np.concatenate([x, y])), fovy=str(fovy)))


def state_hash(state: np.ndarray) -> str:
    """Content hash of a state vector (sha256 of its float64 little-endian bytes, 16 hex digits)."""
    return hashlib.sha256(np.ascontiguousarray(state, dtype="<f8").tobytes()).hexdigest()[:16]
