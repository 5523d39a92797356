"""The official worker's hard reset from a copy of the task's compiled model is robosuite's own.

A hard reset rebuilds a task's XML and compiled it afresh (2.7 of 3.2 s); the worker compiles it
once and gives each later reset a copy (``gdbench.official.worker.robosuite14.copy_compiled_models``). For the
first task of every official suite (and of one LIBERO-PRO kind), trial 1 restored after trial 0
from a copied model must give the same first frames, state and, after a few steps, the same
simulator state as trial 1 restored by a worker that compiles at every reset, as openpi's loop
does. The fidelity tests check whole episodes against openpi's own loop.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from gdbench.official.client import LiberoProcess

CAMERAS = ("agentview", "robot0_eye_in_hand")
SUITES = ("libero_spatial", "libero_object", "libero_goal", "libero_10", "libero_90", "libero_spatial_swap")
ACTIONS = np.random.default_rng(3).uniform(-0.6, 0.6, (6, 7))


def trial_one(suite: str, reuse_model: bool) -> tuple[str, dict[str, int]]:
    """Digest of trial 1's first frames, state and its state after six steps, and the model builds."""
    proc = LiberoProcess()
    try:
        proc.call("open", suite=suite, index=0, image_size=128, cameras=CAMERAS, reuse_model=reuse_model)
        if reuse_model:
            proc.call("restore", trial=0)  # compiles; trial 1 below gets a copy
        proc.call("restore", trial=1, read=CAMERAS)
        digest = hashlib.sha256()
        obs = proc.call("observe", cameras=CAMERAS)
        for key in ("agentview_image", "robot0_eye_in_hand_image", "state"):
            digest.update(np.ascontiguousarray(obs[key]).tobytes())
        for i, action in enumerate(ACTIONS):
            proc.call("step", action=action, read=CAMERAS if i == len(ACTIONS) - 1 else ())
        obs = proc.call("observe", cameras=CAMERAS)
        digest.update(np.ascontiguousarray(obs["agentview_image"]).tobytes())
        digest.update(np.asarray(proc.call("sim_state"), dtype="<f8").tobytes())
        return digest.hexdigest(), proc.call("model_builds")
    finally:
        proc.close()


@pytest.mark.parametrize("suite", SUITES)
def test_a_reset_from_the_compiled_model_is_robosuites_hard_reset(suite: str) -> None:
    copied, builds = trial_one(suite, reuse_model=True)
    fresh, fresh_builds = trial_one(suite, reuse_model=False)
    assert builds["compiled"] == 1 and builds["copied"] >= 2, builds  # the reuse did happen
    assert fresh_builds["copied"] == 0, fresh_builds
    assert copied == fresh
