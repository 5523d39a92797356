"""GL backend selection, seen from fresh processes (the choice is made once per process)."""

from __future__ import annotations

import os
import subprocess
import sys

from gdbench.paths import REPO_DIR


def _python(code: str, **env: str) -> subprocess.CompletedProcess[str]:
    base = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env={**base, **env},
                          cwd=REPO_DIR, timeout=300, check=False)


def test_backend_is_chosen_before_mujoco_loads() -> None:
    p = _python("import os, gdbench.sim, mujoco; from gdbench.sim.gl import select_backend; "
                "c = select_backend(); print(c.backend, os.environ['MUJOCO_GL'], c.late)")
    assert p.returncode == 0, p.stderr
    backend, env_value, late = p.stdout.split()
    assert backend == env_value and backend in ("egl", "osmesa") and late == "False"


def test_user_choice_wins() -> None:
    p = _python("import gdbench.sim; from gdbench.sim.gl import select_backend; print(select_backend().reason)",
                MUJOCO_GL="osmesa")
    assert p.returncode == 0 and "set by the user" in p.stdout


def test_mujoco_imported_first_gives_a_clear_render_error() -> None:
    code = (
        "import mujoco\n"  # MuJoCo now keeps its own default backend (glfw, no display here)
        "import gdbench.sim\n"
        "from gdbench.families.gym import make_env\n"
        "env = make_env('libero_spatial', 'table_center', cameras=('agentview',), image_size=16)\n"
        "try:\n"
        "    env.reset(options={'trial': 0})\n"
        "except Exception as e:\n"
        "    print(type(e).__name__, '|', e)\n"
        "else:\n"
        "    print('rendered')\n"
    )
    p = _python(code)
    assert p.returncode == 0, p.stderr[-2000:]
    if "rendered" in p.stdout:  # a machine where MuJoCo's default backend works (a display): nothing to report
        return
    assert p.stdout.startswith("RenderError |"), p.stdout
    assert "imported before gdbench" in p.stdout and "MUJOCO_GL=" in p.stdout
