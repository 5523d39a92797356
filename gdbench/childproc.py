"""A program in another interpreter, driven over a framed request/reply pipe.

gdbench starts two such programs: the official LIBERO benchmark's worker (robosuite 1.4,
``gdbench/official/worker``) and a LeRobot checkpoint's worker (LeRobot's interpreter,
``lerobot_env_gdbench.policy_worker``). Both read ``(method, kwargs)`` frames on stdin and answer
``("ok", value)`` or ``("error", type, message, traceback)`` on stdout, and print anything else on
stderr, whose last lines are kept for the message when the program dies. The frames' encoding is
the caller's (``read_frame`` / ``write_frame``): the benchmark's worker pickles numpy arrays, the
LeRobot pipe sends them as bytes (numpy 1 and 2 on its two ends).
"""

from __future__ import annotations

import contextlib
import subprocess
import threading
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any


class ChildProcess:
    """``cmd`` started with ``env``; :meth:`call` sends one request and returns its reply's value, raising
    ``error`` when the child reports an error (``"<type> in <where> during <method>: ..."``) or dies (a
    message naming ``name``, the method, the exit code and the child's last output). ``hint(output)`` may add advice to a death's message (a missing package)."""

    def __init__(self, cmd: list[str], env: dict[str, str], *, name: str, where: str = "",
                 read_frame: Callable[[IO[bytes]], Any], write_frame: Callable[[IO[bytes], Any], None],
                 error: type[Exception], cwd: Path | None = None, hint: Callable[[str], str] | None = None,
                 tail: int = 10) -> None:
        self.name, self.where, self.error, self.hint, self.tail = name, where or name, error, hint, tail
        self._read, self._write = read_frame, write_frame
        self.python = cmd[0]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     env=env, cwd=str(cwd) if cwd else None)
        self.stderr: deque[str] = deque(maxlen=max(30, 4 * tail))
        self._drain = threading.Thread(target=self._read_stderr, daemon=True)
        self._drain.start()

    def _read_stderr(self) -> None:
        assert self.proc.stderr is not None
        for line in iter(self.proc.stderr.readline, b""):
            self.stderr.append(line.decode(errors="replace").rstrip())

    def call(self, method: str, error: type[Exception] | None = None, **kwargs: Any) -> Any:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        error = error or self.error
        try:
            self._write(self.proc.stdin, (method, kwargs))
            reply = self._read(self.proc.stdout)
        except (EOFError, BrokenPipeError, OSError) as e:
            try:
                code = self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                code = self.proc.wait()
            self._drain.join(timeout=2)
            tail = "\n".join(list(self.stderr)[-self.tail:])
            advice = self.hint(tail) if self.hint else ""
            raise error(f"{self.name} ({self.python}) died during {method} (exit code {code}, {type(e).__name__})"
                        f"{'; ' + advice if advice else ''}; its last output:\n{tail}") from None
        if reply[0] == "ok":
            return reply[1]
        _, kind, message, trace = reply
        last = " | ".join(line.strip() for line in trace.strip().splitlines()[-3:])
        raise error(f"{kind} in {self.where} during {method}: {message} [{last}]")

    def close(self) -> None:
        if self.proc.poll() is None:
            with contextlib.suppress(self.error):  # a child that cannot answer is killed below
                self.call("close")
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for stream in (self.proc.stdin, self.proc.stdout):
            if stream is not None:
                try:
                    stream.close()
                except OSError:  # a child that died leaves unflushed bytes in its pipe
                    pass
        self._drain.join(timeout=2)
        if self.proc.stderr is not None:
            self.proc.stderr.close()
