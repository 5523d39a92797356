"""Test session set-up: gdbench selects the headless GL backend before any test module imports MuJoCo."""

import gdbench.sim  # noqa: F401


def set_joint(env, key: str, value: float) -> None:
    """Put a fixture part's joint (``"fixture.part"``) at ``value`` and recompute the kinematics."""
    import mujoco

    d = env.scene.mj_data
    d.qpos[env.scene.part_qpos_adr[key]] = value
    mujoco.mj_forward(env.scene.mj_model, d)
