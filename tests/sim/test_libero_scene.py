"""The official scene facts' pure parts (no simulator): the joint positions the scripted expert
aims for mean what LIBERO's own predicates check."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from gdbench.official.worker.scene_facts import _ranges, upright
from gdbench.policies.expert.articulated import openness
from gdbench.suites.goals import JOINT_STATES

# LIBERO's articulation ranges and joint limits (WoodenCabinet's drawers, FlatStove's knob, Microwave's door)
DRAWER = {"default_open_ranges": [-0.16, -0.14], "default_close_ranges": [0.0, 0.005]}
KNOB = {"default_turnon_ranges": [0.5, 2.1], "default_turnoff_ranges": [-0.005, 0.0]}


def fixture(art: dict) -> SimpleNamespace:
    return SimpleNamespace(object_properties={"articulation": art})


def test_a_drawer_open_and_shut_by_gdbenchs_thresholds_is_so_by_libero() -> None:
    closed, opened = _ranges(fixture(DRAWER), "slide", (-0.16, 0.01))
    assert (closed, opened) == (0.01, -0.16)
    spec = {"closed": closed, "opened": opened}
    # the least-open joint position gdbench calls open is open for LIBERO (qpos < -0.14), and so on
    at_open = closed + JOINT_STATES["Open"][1] * (opened - closed)
    at_shut = closed + JOINT_STATES["Close"][1] * (opened - closed)
    assert at_open < max(DRAWER["default_open_ranges"]) and openness(spec, at_open) == pytest.approx(0.9)
    assert at_shut > min(DRAWER["default_close_ranges"])


def test_a_knob_turned_on_by_gdbenchs_threshold_is_on_for_libero() -> None:
    closed, opened = _ranges(fixture(KNOB), "hinge_on", (-0.005, 2.1))
    assert (closed, opened) == (-0.005, 2.1)
    at_on = closed + JOINT_STATES["TurnOn"][1] * (opened - closed)
    assert at_on >= min(KNOB["default_turnon_ranges"])


@pytest.mark.parametrize("up", [0, 1, 2])
def test_the_upright_frame_turns_a_y_up_mesh_so_its_third_axis_points_up(up: int) -> None:
    # a body whose axis `up` points up in the world (official meshes are often modelled y-up)
    rot = np.roll(np.eye(3), 2 - up, axis=0)  # a permutation: world z <- body axis `up`
    if np.linalg.det(rot) < 0:
        rot[:, 0] *= -1
    q = upright(rot)
    frame = rot @ q
    assert np.allclose(frame[:, 2], [0, 0, 1]) and np.isclose(np.linalg.det(frame), 1.0)
