"""Turn :class:`~gdbench.catalogue.ObjectModel` descriptions into robosuite MJCF objects.

Movable objects get a free joint; fixtures are static. A fixture's :class:`Part` s become child
bodies, each on its own slide or hinge joint (damped, with a little friction loss so a drawer
stays where the hand left it), with collision and visual geoms like the root's.
"""

from __future__ import annotations

import math

import numpy as np
from robosuite.models.objects import CompositeObject
from robosuite.utils.mjcf_utils import array_to_string, new_body, new_element, new_geom, new_joint

from gdbench.catalogue import Geom, ObjectModel, Part

SOLREF = (0.01, 1.0)
SOLIMP = (0.95, 0.99, 0.001)


def _yaw_quat(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


class ArticulatedObject(CompositeObject):
    """A ``CompositeObject`` whose root body carries jointed child bodies (drawers, knobs, doors)."""

    def __init__(self, name: str, model: ObjectModel, **kwargs: object) -> None:
        self._model_parts = model.parts
        self._friction = model.friction
        self._density = model.density
        super().__init__(name=name, **kwargs)  # type: ignore[arg-type]

    def _geom_elements(self, part: Part, i: int, g: Geom) -> list:
        attrs = {"name": f"{part.name}_g{i}", "type": g.type, "size": array_to_string(g.size),
                 "pos": array_to_string(g.pos), "quat": array_to_string(_yaw_quat(g.yaw))}
        out = []
        if g.collide:
            col = dict(attrs, **self.get_collision_attrib_template())
            col.update(friction=array_to_string([self._friction, 0.005, 0.0001]), condim="4",
                       solref=array_to_string(SOLREF), solimp=array_to_string(SOLIMP), density=str(self._density))
            out.append(new_geom(**col))
        vis = dict(attrs, **self.get_visual_attrib_template())
        vis["name"] += "_vis"
        vis["rgba"] = array_to_string(g.rgba)
        out.append(new_geom(**vis))
        return out

    def _get_object_subtree(self):
        root = super()._get_object_subtree()
        for part in self._model_parts:
            body = new_body(name=part.name, pos=array_to_string(part.pos))
            spring = {"stiffness": str(part.stiffness), "springref": str(part.closed)} if part.stiffness else {}
            body.append(new_joint(name=f"{part.name}_joint", type=part.joint, axis=array_to_string(part.axis),
                                  range=array_to_string(part.limits), limited="true",
                                  damping=str(part.damping), frictionloss=str(part.frictionloss),
                                  armature="0.01", **spring))
            if part.mass > 0:
                body.append(new_element("inertial", None, pos="0 0 0", mass=str(part.mass),
                                        diaginertia="1e-5 1e-5 1e-5"))
            for i, g in enumerate(part.geoms):
                for el in self._geom_elements(part, i, g):
                    body.append(el)
            root.append(body)
        return root


def to_mujoco_object(name: str, model: ObjectModel) -> CompositeObject:
    """Build the robosuite object for ``model`` under instance ``name``."""
    geoms = list(model.geoms)
    kwargs = dict(  # noqa: C408 - keyword names mirror CompositeObject
        total_size=list(model.half_size),
        geom_types=[g.type for g in geoms],
        geom_sizes=[list(g.size) for g in geoms],
        geom_locations=[list(g.pos) for g in geoms],
        geom_quats=[_yaw_quat(g.yaw) for g in geoms],
        geom_names=[f"g{i}" for i in range(len(geoms))],
        geom_rgbas=[list(g.rgba) for g in geoms],
        geom_frictions=[[model.friction, 0.005, 0.0001]] * len(geoms),
        geom_condims=[4] * len(geoms),
        density=[model.density if g.collide else 0.0 for g in geoms],
        solref=SOLREF,
        solimp=SOLIMP,
        locations_relative_to_center=True,
        joints=None if model.fixture else [{"type": "free", "damping": "0.0005"}],
        obj_types=["all" if g.collide else "visual" for g in geoms],
        duplicate_collision_geoms=True,
    )
    if model.parts:
        if not model.fixture:
            raise ValueError(f"{model.kind}: only fixtures can have moving parts")
        return ArticulatedObject(name, model, **kwargs)
    return CompositeObject(name=name, **kwargs)
