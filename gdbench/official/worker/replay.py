"""numpy's global generator and LIBERO's samplers as openpi's loop has them before each trial's reset.

openpi runs a task's trials 0, 1, ... in one env seeded once, and each reset draws from numpy's
global generator; :class:`OpenpiTrials` gives trial i the generator and samplers openpi's trial i
starts from, in any process, in any order, whatever else the worker ran before.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .robosuite14 import ModelCache


class OpenpiTrials:
    """The generator before each trial's reset and LIBERO's joint-state samplers, for one task's env.

    Made right after ``env.seed``: the generator then is the one before trial 0's reset. ``inner`` is
    robosuite's env (``OffScreenRenderEnv(...).env``), ``models`` the worker's compiled models.
    """

    def __init__(self, inner: Any, models: ModelCache) -> None:
        self.inner, self.models = inner, models
        self.rng_before: dict[int, Any] = {0: np.random.get_state()}  # the generator before trial i's reset
        self.built: tuple[np.ndarray, np.ndarray] | None = None  # the model's fixture placement as built
        self.samplers_per_build: list[Any] | None = None  # LIBERO's joint-state samplers of one model build

    def generator_before(self, trial: int) -> Any:
        """numpy's global generator as openpi's loop has it before trial ``trial``'s reset.

        Each reset draws the fixtures' placement (which the init state does not hold: they sit in
        the model) and the robot's start from that generator; steps draw nothing. So trial i's scene
        is the one after i resets. A reset's draws are its ``_reset_internal``'s (no model is built
        there), so resets not run here are replayed cheaply.

        A replay runs on the simulation as a hard reset leaves it (the model's fixture placement as
        the XML has it, the data reset), not as the last episode left it: the placement samplers
        read the simulation (an object placed in a drawer reads the drawer's site), so how often
        they reject a draw, and so what the generator holds after, depends on it.
        """
        from robosuite.utils.errors import RandomizationError

        k = max(j for j in self.rng_before if j <= trial)
        while k < trial:
            np.random.set_state(self.rng_before[k])
            while True:  # ControlEnv.reset retries a placement that failed, drawing again
                self._as_built()
                self.samplers_as_openpi(k + 2)
                try:
                    self.inner._reset_internal()
                    break
                except RandomizationError:
                    continue
            k += 1
            self.record(k, np.random.get_state())
        return self.rng_before[trial]

    def samplers_as_openpi(self, loads: int) -> None:
        """LIBERO's joint-state samplers as ``loads`` model builds leave them.

        Each model build (every hard reset) *appends* the task's joint-state samplers (drawers set
        open or closed, knobs turned) to one list, and each reset runs every sampler in it, each
        drawing from the generator: in openpi's loop the reset of trial i runs them i + 2 times over
        (the env's constructor built the model once, trials 0 .. i each once more). The list is set
        to that before a reset, whatever this worker ran before, so trial i draws what openpi's
        trial i drew (and the placement after them is openpi's).
        """
        inner = self.inner
        if self.samplers_per_build is None:
            self.samplers_per_build = list(inner.object_property_initializers)  # after the constructor's build
        inner.object_property_initializers = self.samplers_per_build * loads

    def record(self, trial: int, state: Any) -> None:
        """``state`` is the generator before trial ``trial``'s reset (checked against a replay's, if known)."""
        known = self.rng_before.get(trial)
        if known is not None and not (np.array_equal(known[1], state[1]) and known[2:] == state[2:]):
            raise RuntimeError(f"the generator before trial {trial} differs between a reset and its replay")
        self.rng_before[trial] = state

    def _as_built(self) -> None:
        """The simulation as a hard reset builds it, before its ``_reset_internal``: the placement
        the model's XML gives the fixtures (a reset moves them in the model) and fresh data."""
        import mujoco

        sim = self.inner.sim
        model, data = sim.model._model, sim.data._data
        if self.built is None:
            xml = self.inner.model.get_xml()
            processor = getattr(self.inner, "_xml_processor", None)
            fresh = self.models.compiled(processor(xml) if processor is not None else xml)
            self.built = (fresh.body_pos.copy(), fresh.body_quat.copy())
        model.body_pos[:], model.body_quat[:] = self.built
        mujoco.mj_resetData(model, data)
        mujoco.mj_forward(model, data)
