"""Headless OpenGL backend selection for MuJoCo rendering.

MuJoCo reads ``MUJOCO_GL`` when its rendering module is first imported, so the choice must be
made before ``mujoco``/``robosuite`` are imported. :func:`select_backend` is called by
``gdbench.sim`` on import (it only sets environment variables; it never imports MuJoCo) and:

* keeps the user's ``MUJOCO_GL`` when it is set (and derives ``PYOPENGL_PLATFORM`` from it);
* picks ``egl`` when a GPU render node is present and an EGL context really initialises, tested
  in a throw-away subprocess so that a broken driver cannot crash this process;
* falls back to ``osmesa`` (software rendering, Debian's ``libosmesa6``) otherwise.
"""

from __future__ import annotations

import glob
import os
import subprocess
import sys
from dataclasses import dataclass

VALID_BACKENDS = ("egl", "osmesa", "glfw")

_EGL_PROBE = """
import os
os.environ["MUJOCO_GL"] = "egl"; os.environ["PYOPENGL_PLATFORM"] = "egl"
import mujoco
m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=".1"/></worldbody></mujoco>')
r = mujoco.Renderer(m, 8, 8)
d = mujoco.MjData(m)
r.update_scene(d)
r.render()
print("ok")
"""


@dataclass(frozen=True)
class BackendChoice:
    """Which GL backend is in use and why; ``late`` when MuJoCo was imported before the choice."""

    backend: str
    reason: str
    late: bool = False

    def hint(self) -> str:
        """Advice for a failed GL context."""
        if self.late:
            return (f"mujoco was imported before gdbench could select the {self.backend} backend, so MuJoCo kept "
                    f"its own default; import gdbench.sim before mujoco/robosuite, or export MUJOCO_GL={self.backend}")
        return "on a machine without a GPU install Debian's libosmesa6 (make setup) and use MUJOCO_GL=osmesa"


_choice: BackendChoice | None = None


def _egl_works(timeout: float = 30.0) -> bool:
    if not glob.glob("/dev/dri/renderD*") and not glob.glob("/dev/nvidia*"):
        return False
    try:
        out = subprocess.run(
            [sys.executable, "-c", _EGL_PROBE], capture_output=True, text=True, timeout=timeout, check=False
        )
    except (OSError, subprocess.TimeoutExpired):
        return False
    return out.returncode == 0 and out.stdout.strip().endswith("ok")


def select_backend() -> BackendChoice:
    """Choose and export the GL backend (idempotent; never imports MuJoCo)."""
    global _choice
    if _choice is not None:
        return _choice
    late = "mujoco" in sys.modules
    user = os.environ.get("MUJOCO_GL")
    if user:
        if user not in VALID_BACKENDS:
            reason = f"MUJOCO_GL={user!r} set by the user (not one of {', '.join(VALID_BACKENDS)})"
        else:
            reason = f"MUJOCO_GL={user} set by the user"
        if user in ("egl", "osmesa"):
            os.environ.setdefault("PYOPENGL_PLATFORM", user)
        _choice = BackendChoice(user, reason)  # the user's choice was in place before any import
        return _choice
    if _egl_works():
        backend, reason = "egl", "a GPU render device initialised an EGL context"
    else:
        backend, reason = "osmesa", "no working EGL device (no GPU); software rendering via OSMesa"
    os.environ["MUJOCO_GL"] = backend
    os.environ["PYOPENGL_PLATFORM"] = backend
    _choice = BackendChoice(backend, reason, late)
    return _choice
