"""``object_shift`` on the official LIBERO scenes (applied in the benchmark's interpreter, see
gdbench/official/worker/layout.py): swap trades two objects' places (one of the goal's first),
``medium`` moves each movable object 6 cm, the trial still pairs with its clean one, no goal holds
at the start, and the same trial gets the same moved scene in another process."""

from __future__ import annotations

import numpy as np
import pytest

from gdbench.families import open_task
from gdbench.official.client import OfficialLiberoEnv

SUITE = "official_libero_object"
TASK = "pick_up_the_alphabet_soup_and_place_it_in_the_basket"
GOAL_OBJECTS = {"alphabet_soup_1", "basket_1"}


def restored(trial: int, perturb: tuple[str, ...] = ()) -> tuple[dict, dict, dict]:
    """Trial ``trial``'s info, the privileged poses and the perturbation detail, in a fresh env."""
    task, hashes = open_task(SUITE, TASK)
    env = OfficialLiberoEnv(task, init_states=hashes, cameras=(), privileged=True, perturbations=perturb)
    try:
        info = env.restore_trial({"trial": trial})
        return info, env.observe(())["privileged"], env.perturbation_detail()
    finally:
        env.close()


@pytest.fixture(scope="module")
def clean() -> tuple[dict, dict, dict]:
    return restored(0)


def test_swap_trades_two_places_one_of_them_the_goals(clean: tuple[dict, dict, dict]) -> None:
    info0, poses0, detail0 = clean
    assert detail0 == {}
    info, poses, detail = restored(0, ("object_shift=swap",))
    d = detail["object_shift=swap"]
    a, b = d["swapped"]
    assert {a, b} & GOAL_OBJECTS
    assert info["init_state_hash"] == info0["init_state_hash"]  # pairs with the clean trial
    assert d["changed"] and d["perturbed_state_hash"] != info0["init_state_hash"]
    for x, y in ((a, b), (b, a)):
        np.testing.assert_allclose(poses[x][:2], poses0[y][:2], atol=1e-9)  # x stands where y stood
        assert poses[x][2] == pytest.approx(poses0[x][2], abs=1e-9)  # at its own height
    for other in set(d["movable"]) - {a, b}:
        np.testing.assert_array_equal(poses[other][:3], poses0[other][:3])
    assert not any(info["subgoals"].values()) and not info["success"]
    # another process draws the same swap for this trial
    _, again, detail_again = restored(0, ("object_shift=swap",))
    assert detail_again == detail
    np.testing.assert_array_equal(again[a], poses[a])


def test_medium_moves_each_object_six_centimetres(clean: tuple[dict, dict, dict]) -> None:
    _, poses0, _ = clean
    info, poses, detail = restored(0, ("object_shift=medium",))
    objects = detail["object_shift=medium"]["objects"]
    moved = [n for n, o in objects.items() if "kept" not in o]
    assert len(moved) >= 3, objects
    for n in moved:
        step = np.asarray(poses[n][:2]) - np.asarray(poses0[n][:2])
        np.testing.assert_allclose(step, objects[n]["offset_m"], atol=1e-4)
        assert np.linalg.norm(step) == pytest.approx(0.06, abs=1e-4)
    assert not info["success"]
