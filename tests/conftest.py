"""Test session set-up: gdbench selects the headless GL backend before any test module imports MuJoCo.

Tiers: ``make test`` runs everything (CI); ``make test-fast`` (``-m "not slow"``) the unit tests and
one real episode per suite family. A module listed in :data:`SLOW_MODULES` runs many real
simulations, subprocesses or training steps and is marked ``slow`` as a whole; a new test module
is fast unless listed here.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

import gdbench.sim  # noqa: F401

SLOW_MODULES = {
    "test_ablate", "test_api", "test_articulated", "test_baselines", "test_cli_run", "test_demos", "test_official_demos",
    "test_determinism", "test_env", "test_expert", "test_faults", "test_gaussiandream_train", "test_goal_scene", "test_kitchen",
    "test_full_disk", "test_lerobot_eval", "test_long_fixtures", "test_metaworld_demos", "test_official", "test_official_expert", "test_official_fidelity",
    "test_official_remote", "test_official_reset", "test_official_shift",
    "test_install", "test_perturb_scene_slow", "test_ray", "test_record", "test_remote", "test_shards", "test_until_decided",
    "test_workers",
}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if item.module is not None and item.module.__name__.rpartition(".")[2] in SLOW_MODULES:
            item.add_marker(pytest.mark.slow)


@pytest.fixture(autouse=True, scope="module")
def one_torch_thread(request: pytest.FixtureRequest) -> Iterator[None]:
    """The native model's tests (tests/models) run torch on one thread: ``make test`` runs two test
    modules at once on two cores, and torch's default of one thread per core then makes small ops
    contend (a 6 s test took minutes)."""
    if "models" not in request.path.parts:
        yield
        return
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def set_joint(env, key: str, value: float) -> None:
    """Put a fixture part's joint (``"fixture.part"``) at ``value`` and recompute the kinematics."""
    import mujoco

    d = env.scene.mj_data
    d.qpos[env.scene.part_qpos_adr[key]] = value
    mujoco.mj_forward(env.scene.mj_model, d)
