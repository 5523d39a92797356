"""The Goal suite's scene: regions beside a fixture (the stove's front), a bowl holding a box, the
wine rack holding a bottle. Objects are set down by hand and the predicates read after settling."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import gdbench.sim  # noqa: F401 - headless GL backend first
from gdbench.catalogue import build_model
from gdbench.families import load_suite
from gdbench.families.gym import make_env
from gdbench.geometry import quat_to_mat
from gdbench.sim.env import GdbenchEnv
from gdbench.sim.predicates import TABLE

NOOP = np.array([0, 0, 0, 0, 0, 0, -1.0])


@pytest.fixture(scope="module")
def suite():
    return load_suite("libero_goal")


def _env(suite, task: str) -> GdbenchEnv:
    env = make_env(suite.name, task, cameras=())
    env.reset(options={"trial": 0})
    return env


def _put(env: GdbenchEnv, name: str, pos: np.ndarray, settle: int = 20) -> dict[str, bool]:
    scene = env.scene
    d = scene.mj_data
    a = scene.free_qpos_adr[name]
    d.qpos[a: a + 3] = pos
    d.qpos[a + 3: a + 7] = [1, 0, 0, 0]
    d.qvel[:] = 0.0
    mujoco.mj_forward(scene.mj_model, d)
    info: dict = {}
    for _ in range(settle):
        _, _, _, info = env.advance(NOOP)
    return info["subgoals"]


def _region_world(env: GdbenchEnv, fixture: str, region: str) -> np.ndarray:
    pos, quat = env.scene.object_poses()
    i = env.scene.object_index[fixture]
    r = build_model(env.task.object(fixture).kind).regions[region]
    return pos[i] + quat_to_mat(quat[i]) @ np.asarray(r.center)


def test_on_a_patch_of_table_beside_the_stove(suite) -> None:
    env = _env(suite, "push_plate_to_front_of_stove")
    try:
        goal = "On(plate, stove.front)"
        front = _region_world(env, "stove", "front")
        half = build_model("plate").half_size[2]
        assert _put(env, "plate", front + np.array([0, 0, half + 0.002]))[goal]
        # the same spot, but held up off the table: not on the table there
        env.reset(options={"trial": 0})
        scene = env.scene
        lifted = _put(env, "plate", front + np.array([0, 0, 0.10]), settle=1)
        assert not lifted[goal]
        assert (TABLE, scene.object_index["plate"]) not in scene.contact_pairs()
        # on the table, 12 cm beside the patch: no
        env.reset(options={"trial": 0})
        assert not _put(env, "plate", front + np.array([0, 0.08 + 0.12, half + 0.002]))[goal]
        assert (TABLE, scene.object_index["plate"]) in scene.contact_pairs()
    finally:
        env.close()


def test_cream_cheese_fits_in_the_large_bowl(suite) -> None:
    env = _env(suite, "put_cream_cheese_in_bowl")
    try:
        bowl = env.scene.object_poses()[0][env.scene.object_index["bowl"]]
        bowl_model, cheese = build_model("large_black_bowl"), build_model("cream_cheese")
        floor = bowl[2] + bowl_model.regions["top"].center[2]
        truth = _put(env, "cream_cheese", np.array([bowl[0], bowl[1], floor + cheese.half_size[2] + 0.003]))
        assert truth["In(cream_cheese, bowl.inside)"]
        cheese_pos = env.scene.object_poses()[0][env.scene.object_index["cream_cheese"]]
        assert cheese_pos[2] - cheese.half_size[2] < floor + 0.01  # lying flat on the bowl's floor
        env.reset(options={"trial": 0})
        assert not _put(env, "cream_cheese", bowl + np.array([0.15, 0.0, 0.0]))["In(cream_cheese, bowl.inside)"]
    finally:
        env.close()


def test_wine_rack_holds_the_bottle_upright(suite) -> None:
    env = _env(suite, "put_wine_bottle_on_rack")
    try:
        top = _region_world(env, "wine_rack", "top")
        bottle = build_model("wine_bottle")
        assert _put(env, "wine_bottle", top + np.array([0.01, -0.01, -bottle.bottom + 0.003]), settle=30)[
            "On(wine_bottle, wine_rack.top)"]
        quat = env.scene.object_poses()[1][env.scene.object_index["wine_bottle"]]
        assert quat_to_mat(quat)[2, 2] > 0.99  # still standing
    finally:
        env.close()
