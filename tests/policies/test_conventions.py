"""Observation conventions: orientation, resizing, keys and state, on real renders; refusals."""

from __future__ import annotations

import numpy as np
import pytest
from openpi_client import image_tools

from gdbench.errors import UnknownNameError
from gdbench.families import load_suite
from gdbench.families.init_states import load_task_states
from gdbench.policies.base import Requirements
from gdbench.policies.conventions import CONVENTIONS, ConventionError, get_convention, resize_with_pad
from gdbench.protocol.episode import check_policy_fits
from gdbench.sim.env import GdbenchEnv


@pytest.fixture(scope="module")
def raw_obs() -> dict:
    task = load_suite("libero_spatial").task("on_stove")
    env = GdbenchEnv(task, init_states=load_task_states(task), cameras=("agentview", "robot0_eye_in_hand"),
                     image_size=256)
    env.restore_trial({"trial": 0})
    obs = env.observe()
    env.close()
    return obs


@pytest.mark.parametrize("shape", [(256, 256, 3), (128, 96, 3), (96, 160, 3), (3, 64, 64, 3)])
def test_resize_with_pad_matches_openpi_client(shape: tuple[int, ...]) -> None:
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, shape, dtype=np.uint8)
    ours = resize_with_pad(img, 224, 224)
    theirs = image_tools.resize_with_pad(img, 224, 224)
    assert ours.shape == theirs.shape == (*shape[:-3], 224, 224, 3)
    assert ours.dtype == np.uint8
    np.testing.assert_array_equal(ours, theirs)


def test_libero_rotates_180_and_resizes(raw_obs: dict) -> None:
    conv = get_convention("libero")
    out = conv.encode(raw_obs)
    assert set(out) == {"observation/image", "observation/wrist_image", "observation/state", "prompt"}
    raw = raw_obs["agentview_image"]
    assert raw.shape == (256, 256, 3) and out["observation/image"].shape == (224, 224, 3)
    np.testing.assert_array_equal(out["observation/image"],
                                  image_tools.resize_with_pad(raw[::-1, ::-1], 224, 224))
    np.testing.assert_array_equal(out["observation/wrist_image"],
                                  image_tools.resize_with_pad(raw_obs["robot0_eye_in_hand_image"][::-1, ::-1],
                                                              224, 224))
    # the rotation is really there: not the unrotated render, nor only a vertical flip
    assert not np.array_equal(out["observation/image"], resize_with_pad(raw, 224, 224))
    assert not np.array_equal(out["observation/image"], resize_with_pad(raw[::-1], 224, 224))
    assert out["observation/state"].shape == (8,)
    np.testing.assert_array_equal(out["observation/state"], raw_obs["state"])
    assert out["prompt"] == raw_obs["instruction"] == "pick up the black bowl on the stove and place it on the plate"


def test_libero_history_stack_only_for_the_agent_view(raw_obs: dict) -> None:
    stacked = dict(raw_obs)
    frames = [raw_obs["agentview_image"], raw_obs["agentview_image"][:, ::-1], raw_obs["agentview_image"][::-1]]
    stacked["agentview_image"] = np.stack(frames)
    stacked["robot0_eye_in_hand_image"] = np.stack([raw_obs["robot0_eye_in_hand_image"]] * 3)
    out = get_convention("libero").encode(stacked)
    assert out["observation/image"].shape == (3, 224, 224, 3)
    for i, f in enumerate(frames):  # oldest first, each frame rotated
        np.testing.assert_array_equal(out["observation/image"][i], resize_with_pad(f[::-1, ::-1], 224, 224))
    assert out["observation/wrist_image"].shape == (224, 224, 3)  # the current frame only


def test_gdbench_convention_passes_raw_observations(raw_obs: dict) -> None:
    assert get_convention("gdbench").encode(raw_obs) is raw_obs


def test_requirements_refuse_what_the_convention_cannot_carry() -> None:
    with pytest.raises(ConventionError, match="no privileged state"):
        Requirements(cameras=("agentview",), privileged=True, convention="libero")
    with pytest.raises(ConventionError, match="carries no depth"):
        Requirements(cameras=("agentview",), depth=True, convention="libero")
    with pytest.raises(ConventionError, match="needs camera"):
        Requirements(cameras=("robot0_eye_in_hand",), convention="libero")
    with pytest.raises(ConventionError, match="no key for camera"):
        Requirements(cameras=("agentview", "frontview"), convention="libero")
    with pytest.raises(ValueError, match="must name its observation convention: 'libero'"):
        Requirements(cameras=("agentview",))  # no silent default for images
    assert Requirements().convention == "gdbench"  # no cameras: nothing to orient
    with pytest.raises(UnknownNameError, match="did you mean 'libero'"):
        Requirements(convention="lbero")


def test_robocasa_convention_does_not_fit_the_libero_robot() -> None:
    req = Requirements(cameras=("robot0_agentview_left", "robot0_eye_in_hand"), convention="robocasa")
    with pytest.raises(ConventionError, match="no camera.*robot0_agentview_left"):
        check_policy_fits(req)
    conv = CONVENTIONS["robocasa"]
    assert conv.state_dim == 16 and conv.orientation == "flipud"
    with pytest.raises(ConventionError, match="16-D state"):
        conv.encode({"state": np.zeros(8), "instruction": "x"})
    check_policy_fits(Requirements(cameras=("agentview",), convention="libero"))  # fits
