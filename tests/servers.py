"""Test helper: `gdbench serve` as a real subprocess on 127.0.0.1."""

from __future__ import annotations

import os
import select
import subprocess
import sys
from typing import Any

from gdbench.paths import REPO_DIR

CLI = [sys.executable, "-m", "gdbench.cli"]


def start_server(*args: str, env: dict[str, str] | None = None, stderr: Any = subprocess.PIPE
                 ) -> tuple[subprocess.Popen[str], int]:
    """`gdbench serve ARGS` (pass `--port 0` for a free port); returns it and the port it printed.
    ``stderr``: where its log goes (a file for a server that logs much: nobody drains the pipe)."""
    proc = subprocess.Popen([*CLI, "serve", *args], stdout=subprocess.PIPE, stderr=stderr, text=True,
                            env=env or dict(os.environ), cwd=REPO_DIR)
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], 120)
    line = proc.stdout.readline() if ready else ""
    if "ws://127.0.0.1:" not in line:
        proc.kill()
        raise AssertionError(f"server did not start: {line!r} {proc.stderr.read() if proc.stderr else ''}")
    return proc, int(line.split("ws://127.0.0.1:")[1].split()[0])
