"""Observation conventions: what a policy's ``act`` receives, said once, in one place.

gdbench's environments render images in robosuite's raw orientation (the bottom image row
first: upside down). Policies trained on LIBERO or RoboCasa data saw their images rotated or
flipped by the datasets' clients; sending them raw renders silently gives 0%. So a policy never
receives raw renders unless it asks for them: its card names a convention, the episode runner
encodes every observation with it, and ``run.json`` records it.

- ``gdbench``: the environment's observation as it is (``state`` 8-D, ``instruction``,
  ``<camera>_image`` raw orientation, ``<camera>_depth``, ``privileged`` when asked for). For
  gdbench's own policies (scripted expert, baselines) and researchers who want raw renders.
- ``libero``: what openpi's LIBERO client sends (and the GaussianDream LIBERO client):
  ``observation/image`` (agent view), ``observation/wrist_image`` (wrist view), both rotated
  180 degrees (``img[::-1, ::-1]``) and resized with padding to 224 x 224 uint8;
  ``observation/state`` (8: ``concat(robot0_eef_pos, quat2axisangle(robot0_eef_quat),
  robot0_gripper_qpos)``, openpi's formula on robosuite's observables, built by the environment:
  grip-site position, hand-body axis-angle with the quaternion's sign kept, finger positions);
  ``prompt``.
  With frame history (GaussianDream: offsets 10, 5, 0) ``observation/image`` is the
  ``T x H x W x 3`` stack, oldest first; the wrist image is always the current frame.
- ``robocasa``: the RoboCasa-style kitchens' convention (``robocasa_h50``: PandaOmron, 16-D
  state equal to robosuite 1.5's ``base_to_eef_pos/quat``, ``gripper_qpos``, ``base_pos/quat``
  observables), cameras ``robot0_agentview_left`` as ``observation/image`` (the history stack when
  asked), ``robot0_agentview_right`` as ``observation/image_right``, ``robot0_eye_in_hand`` as
  ``observation/wrist_image``, flipped vertically as RoboCasa datasets store them, at the render
  size (128 x 128 in the public client)); only a suite whose robot has those cameras and state
  can serve it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gdbench.errors import PolicySetupError, UnknownNameError


class ConventionError(PolicySetupError):
    """A policy's requirements or an observation that does not fit its convention."""


def resize_with_pad(images: np.ndarray, height: int, width: int) -> np.ndarray:
    """Resize ``(..., H, W, 3)`` uint8 images to ``height x width`` keeping the aspect ratio,
    padding the rest with black, as LIBERO/openpi clients do (PIL bilinear)."""
    from PIL import Image

    images = np.asarray(images)
    if images.shape[-3:-1] == (height, width):
        return images
    flat = images.reshape(-1, *images.shape[-3:])
    out = np.zeros((flat.shape[0], height, width, flat.shape[-1]), dtype=np.uint8)
    h, w = flat.shape[1:3]
    ratio = max(w / width, h / height)
    rh, rw = int(h / ratio), int(w / ratio)
    top, left = max(0, int((height - rh) / 2)), max(0, int((width - rw) / 2))
    for i, img in enumerate(flat):
        resized = Image.fromarray(np.ascontiguousarray(img)).resize((rw, rh), resample=Image.BILINEAR)
        out[i, top:top + rh, left:left + rw] = np.asarray(resized)
    return out.reshape(*images.shape[:-3], height, width, flat.shape[-1])


ORIENTATIONS = {
    "raw": "robosuite's raw render (bottom row first, upside down)",
    "rot180": "rotated 180 degrees (img[::-1, ::-1]), as LIBERO clients send",
    "flipud": "flipped vertically (img[::-1]), as RoboCasa datasets store",
    "fliplr": "mirrored left to right (img[:, ::-1]), as LeRobot's Meta-World env gives corner2",
}


def orient(image: np.ndarray, orientation: str) -> np.ndarray:
    """Apply ``orientation`` to ``(..., H, W, C)`` images (a view, made contiguous)."""
    if orientation == "raw":
        return image
    if orientation == "rot180":
        return np.ascontiguousarray(image[..., ::-1, ::-1, :])
    if orientation == "flipud":
        return np.ascontiguousarray(image[..., ::-1, :, :])
    if orientation == "fliplr":
        return np.ascontiguousarray(image[..., :, ::-1, :])
    raise ConventionError(f"unknown orientation {orientation!r}; valid: {', '.join(ORIENTATIONS)}")


@dataclass(frozen=True)
class Convention:
    """One observation convention (see the module docstring for the three that exist)."""

    name: str
    description: str
    camera_keys: Mapping[str, str] = field(default_factory=dict)  # env camera -> request key
    required: tuple[str, ...] = ()  # cameras a policy of this convention must ask for
    history_cameras: tuple[str, ...] = ()  # cameras sent as the T x H x W x 3 stack when history > 1
    orientation: str = "raw"
    size: int | None = None  # resize-with-pad target (square); None keeps the render size
    state_dim: int | None = None
    allows_depth: bool = True
    allows_privileged: bool = True
    state_key: str = "observation/state"
    prompt_key: str = "prompt"
    state_slice: int | None = None  # send only the state's first N values (LeRobot's Meta-World: 4 of 39)

    @property
    def passthrough(self) -> bool:
        return not self.camera_keys

    def check(self, req: Any, available_cameras: tuple[str, ...] | None = None,
              state_dim: int | None = None) -> None:
        """Refuse requirements (and a suite's cameras / state size) this convention cannot serve."""
        where = f"observation convention {self.name!r}"
        if not self.passthrough:
            unknown = [c for c in req.cameras if c not in self.camera_keys]
            if unknown:
                raise ConventionError(f"{where} has no key for camera(s) {unknown}; it sends "
                                      f"{', '.join(f'{c} as {k}' for c, k in self.camera_keys.items())}")
            missing = [c for c in self.required if c not in req.cameras]
            if missing:
                raise ConventionError(f"{where} needs camera(s) {missing} (policy asks for {list(req.cameras)})")
        if req.depth and not self.allows_depth:
            raise ConventionError(f"{where} carries no depth; use convention 'gdbench' for depth images")
        if req.privileged and not self.allows_privileged:
            raise ConventionError(f"{where} carries no privileged state; use convention 'gdbench'")
        if available_cameras is not None:
            absent = [c for c in req.cameras if c not in available_cameras]
            if absent:
                raise ConventionError(f"{where}: this suite's robot has no camera(s) {absent}; it renders "
                                      f"{', '.join(available_cameras)}")
        if state_dim is not None and self.state_dim is not None:
            if self.state_slice is not None and state_dim < self.state_slice:
                raise ConventionError(f"{where} sends the first {self.state_slice} values of the state; this "
                                      f"suite's robot has a {state_dim}-D state")
            if self.state_slice is None and state_dim != self.state_dim:
                raise ConventionError(f"{where} sends a {self.state_dim}-D state; this suite's robot has a "
                                      f"{state_dim}-D state")

    def encode(self, obs: dict[str, Any]) -> dict[str, Any]:
        """The policy's view of a gdbench observation (``obs`` as the episode runner builds it)."""
        if self.passthrough:
            return obs
        out: dict[str, Any] = {}
        for cam, key in self.camera_keys.items():
            img = obs.get(f"{cam}_image")
            if img is None:
                continue
            img = np.asarray(img)
            if img.ndim == 4 and cam not in self.history_cameras:
                img = img[-1]  # the current frame
            img = orient(img, self.orientation)
            if self.size is not None:
                img = resize_with_pad(img, self.size, self.size)
            out[key] = img
        state = np.asarray(obs["state"], dtype=np.float64)
        if self.state_slice is not None:
            state = state[: self.state_slice]
        if self.state_dim is not None and state.shape != (self.state_dim,):
            raise ConventionError(f"observation convention {self.name!r} expects a {self.state_dim}-D state, "
                                  f"the environment gave shape {state.shape}")
        out[self.state_key] = state
        out[self.prompt_key] = str(obs["instruction"])
        return out

    def record(self) -> dict[str, Any]:
        """What ``run.json`` stores about the convention."""
        out = {"name": self.name, "orientation": f"{self.orientation}: {ORIENTATIONS[self.orientation]}",
               "size": self.size, "state_dim": self.state_dim, "keys": dict(self.camera_keys)}
        if self.state_key != "observation/state" or self.prompt_key != "prompt" or self.state_slice is not None:
            out.update(state_key=self.state_key, prompt_key=self.prompt_key, state_slice=self.state_slice)
        return out


CONVENTIONS: dict[str, Convention] = {
    "gdbench": Convention(
        "gdbench", "the environment's observation as it is (raw orientation); for gdbench's own policies"),
    "libero": Convention(
        "libero", "LIBERO/openpi client: agent + wrist view rotated 180 deg, 224x224 with padding, 8-D state",
        camera_keys={"agentview": "observation/image", "robot0_eye_in_hand": "observation/wrist_image"},
        required=("agentview",), history_cameras=("agentview",), orientation="rot180", size=224, state_dim=8,
        allows_depth=False, allows_privileged=False),
    "robocasa": Convention(
        "robocasa", "RoboCasa client: left/right agent views + wrist view flipped vertically, 16-D state",
        camera_keys={"robot0_agentview_left": "observation/image", "robot0_eye_in_hand": "observation/wrist_image",
                     "robot0_agentview_right": "observation/image_right"},
        required=("robot0_agentview_left",), history_cameras=("robot0_agentview_left",), orientation="flipud",
        size=None, state_dim=16, allows_depth=False, allows_privileged=False),
    # LeRobot's own envs (lerobot.envs.libero / lerobot.envs.metaworld, 0.6.1) as its rollout hands them to a
    # policy: the keys of its features_map, images at the render size, state as its env processor builds it
    "lerobot_libero": Convention(
        "lerobot_libero", "LeRobot's LIBERO env: agent + wrist view rotated 180 deg (LiberoProcessorStep) at the "
        "render size, 8-D state (eef pos, axis-angle, gripper qpos)",
        camera_keys={"agentview": "observation.images.image", "robot0_eye_in_hand": "observation.images.image2"},
        orientation="rot180", size=None, state_dim=8, allows_depth=False, allows_privileged=False,
        state_key="observation.state", prompt_key="task"),
    "lerobot_metaworld": Convention(
        "lerobot_metaworld", "LeRobot's Meta-World env: corner2 moved to (0.75, 0.075, 0.7) as its env moves it, "
        "mirrored as its env returns it, 4-D state (hand xyz, gripper)",
        camera_keys={"corner2_lerobot": "observation.image"}, orientation="fliplr", size=None, state_dim=4,
        allows_depth=False, allows_privileged=False, state_key="observation.state", prompt_key="task",
        state_slice=4),
}


def get_convention(name: str) -> Convention:
    if name not in CONVENTIONS:
        raise UnknownNameError("observation convention", name, list(CONVENTIONS))
    return CONVENTIONS[name]
