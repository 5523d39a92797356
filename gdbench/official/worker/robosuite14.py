"""What the worker patches into robosuite 1.4's env, and why each patch changes no frame or state.

Each patch wraps a method of one env instance (``OffScreenRenderEnv(...).env``, robosuite's
``ManipulationEnv``), never robosuite's classes for other envs; they are installed once, when
:class:`~.scene.LiberoScene` builds its env, in this order:

* :class:`CameraGates`: the camera sensors each hard reset makes render only while armed;
* :func:`keep_render_context`: a hard reset keeps its offscreen render context;
* :func:`copy_compiled_models`: a hard reset copies the task's model compiled once
  (:class:`ModelCache`) instead of compiling the same XML again.
"""

from __future__ import annotations

import copy
import hashlib
from collections.abc import Callable
from typing import Any

import numpy as np


class GatedCamera:
    """A camera observable's sensor that renders only while armed (else a placeholder frame).

    The observable's sampling clock is untouched (its sensor is swapped, it is never disabled), so
    an armed step's frame is exactly the frame an always-rendering env returns for that step.
    ``rendered_at`` is the step counter when the sensor last rendered, to check that a read frame
    was rendered during the step it belongs to.
    """

    def __init__(self, sensor: Any, shape: tuple[int, ...], clock: list[int]) -> None:
        self.sensor, self.clock = sensor, clock
        self.placeholder = np.zeros(shape, dtype=np.uint8)
        self.armed = False
        self.rendered_at = -1
        self.renders = 0
        self.__modality__ = sensor.__modality__
        self.__name__ = getattr(sensor, "__name__", "gated_camera")

    def __call__(self, obs_cache: dict[str, Any]) -> Any:
        if not self.armed:
            return self.placeholder
        self.rendered_at = self.clock[0]
        self.renders += 1
        return self.sensor(obs_cache)


class CameraGates:
    """The gated sensors of ``cameras`` (made anew by each hard reset) and the step clock they share.

    ``clock[0]`` counts the steps since the trial started; ``always_render`` arms every gate on every
    step (an always-rendering env, for tests).
    """

    def __init__(self, cameras: tuple[str, ...], image_size: int, always_render: bool = False) -> None:
        self.cameras, self.image_size, self.always_render = tuple(cameras), int(image_size), bool(always_render)
        self.clock = [0]
        self.by_camera: dict[str, GatedCamera] = {}

    def install(self, inner: Any) -> None:
        """Gate the camera sensors robosuite makes at each hard reset, before it first calls them.

        ``reset()`` builds fresh sensors (``_setup_observables``), installs them (``set_sensor``
        calls each once to learn its shape) and forces an observation: six renders per episode
        that nothing reads. The gates, disarmed, answer those with placeholders of the same shape.
        """
        setup = inner._setup_observables

        def gated_setup() -> Any:
            observables = without_renders(inner, setup)
            self.by_camera = {}
            for cam in self.cameras:
                obs = observables[f"{cam}_image"]
                gate = GatedCamera(obs._sensor, (self.image_size, self.image_size, 3), self.clock)
                gate.armed = self.always_render
                obs._sensor = gate
                self.by_camera[cam] = gate
            return observables

        inner._setup_observables = gated_setup

    def arm(self, cameras: tuple[str, ...]) -> None:
        """The frames of ``cameras`` after the next step will be read: render them during it."""
        unknown = [c for c in cameras if c not in self.by_camera]
        if unknown:
            raise KeyError(f"camera(s) {unknown} are not observed; observed: {', '.join(self.by_camera)}")
        for cam, gate in self.by_camera.items():
            gate.armed = self.always_render or cam in cameras

    def rendered_now(self, cam: str) -> bool:
        """Whether ``cam`` rendered during the current step (so its frame is the official one)."""
        gate = self.by_camera.get(cam)
        if gate is None:
            raise KeyError(f"camera {cam!r} is not observed; observed: {', '.join(self.by_camera)}")
        return gate.rendered_at == self.clock[0]

    def render_counts(self) -> dict[str, int]:
        return {cam: g.renders for cam, g in self.by_camera.items()}


def without_renders(inner: Any, setup: Callable[[], Any]) -> Any:
    """``setup()`` with the simulation's renders answered by black frames of the asked size.

    Making an observable calls its sensor once to check it (robosuite's
    ``_check_sensor_validity``): each hard reset rendered both cameras for a shape nothing reads
    (a quarter of a second here). A render reads the simulation and changes nothing in it, so
    answering it with a placeholder of the same shape changes no later frame or state.
    """
    sim = inner.sim

    def placeholder(camera_name: Any = None, width: int = 0, height: int = 0, depth: bool = False,
                    **_: Any) -> Any:
        rgb = np.zeros((int(height), int(width), 3), dtype=np.uint8)
        return (rgb, np.zeros((int(height), int(width)), dtype=np.float32)) if depth else rgb

    sim.render = placeholder  # an instance attribute shadowing MjSim.render
    try:
        return setup()
    finally:
        del sim.render


class ModelCache:
    """The model compiled from one processed XML text (one task's at a time), and the hard resets'
    model builds since the worker opened the task: ``compiled`` from XML, ``copied`` from a cached model."""

    def __init__(self) -> None:
        self.models: dict[str, Any] = {}  # sha256 of a processed XML text -> its compiled model
        self.builds = {"compiled": 0, "copied": 0}

    def compiled(self, xml: str) -> Any:
        """The model compiled from ``xml`` (the processed XML text), compiled on first use; never stepped."""
        import mujoco

        key = hashlib.sha256(xml.encode()).hexdigest()
        if key not in self.models:
            self.models.clear()  # one task's model at a time
            self.models[key] = mujoco.MjModel.from_xml_string(xml)
            self.builds["compiled"] += 1
        return self.models[key]


def copy_compiled_models(inner: Any, cache: ModelCache) -> None:
    """Compile the task's model once; each hard reset gets a copy of it instead of compiling again.

    A hard reset rebuilds the task's XML (the same text each time: building it draws nothing)
    and compiled it into a new model: 2.7 of a reset's 3.2 s here, meshes and 190 MB of textures
    loaded from disk. ``mj_copyModel`` of the model compiled from the same text is that model,
    array for array, so the reset is otherwise robosuite's own: new simulation, new robot,
    gripper, controllers and observables. A different text (another task) is compiled anew.
    """
    from robosuite.utils import binding_utils

    initialize = inner._initialize_sim
    sim_class = binding_utils.MjSim
    builds = cache.builds

    class CopyingSim(sim_class):  # type: ignore[misc, valid-type]
        @classmethod
        def from_xml_string(cls, xml: str) -> Any:
            model = copy.copy(cache.compiled(xml))
            builds["copied"] += 1
            return sim_class(model)

    def initialize_from_copy(*args: Any, **kwargs: Any) -> None:
        from robosuite.environments import base

        base.MjSim = CopyingSim  # the name robosuite's _initialize_sim builds its simulation with
        try:
            initialize(*args, **kwargs)
        finally:
            base.MjSim = sim_class

    inner._initialize_sim = initialize_from_copy


def keep_render_context(inner: Any) -> None:
    """Keep the offscreen render context across hard resets instead of building it again.

    A hard reset frees the simulation with its render context and builds both again from the
    same XML: the same model, so the context's uploaded textures and meshes stay valid. Building
    it (an OSMesa context, every texture uploaded) cost about a quarter of a reset here (3.4 s
    with it, 2.5 s without). The kept context is bound to the new simulation as a new one would
    be (its constructor's ``forward`` included).
    """
    import mujoco

    destroy, initialize = inner._destroy_sim, inner._initialize_sim
    kept: dict[str, Any] = {}

    def destroy_keeping_context() -> None:
        sim = inner.sim
        if sim is not None and sim._render_context_offscreen is not None:
            kept["context"] = sim._render_context_offscreen
            sim._render_context_offscreen = None  # free() would delete it
        destroy()

    def initialize_with_context(*args: Any, **kwargs: Any) -> None:
        initialize(*args, **kwargs)
        context = kept.pop("context", None)
        if context is not None:
            sim = inner.sim
            context.sim, context.model, context.data = sim, sim.model, sim.data
            context.scn = mujoco.MjvScene(sim.model._model, maxgeom=1000)
            context.gl_ctx.make_current()
            sim.forward()
            sim._render_context_offscreen = context

    inner._destroy_sim, inner._initialize_sim = destroy_keeping_context, initialize_with_context
