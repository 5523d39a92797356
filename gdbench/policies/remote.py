"""The remote adapter: a client of the openpi / GaussianDream websocket policy-server protocol.

It speaks the protocol of PROTOCOLS.md section 4 exactly: connect (no compression, no size
limit, optional ``Authorization: Api-Key <key>`` header), read the server's metadata frame,
then one msgpack-numpy request per query and one reply with ``actions``; a text frame in reply
is a server error. Observations arrive already encoded by the card's convention (``libero``:
``observation/image`` [a ``T x H x W x 3`` stack when the card asks for frame history, as the
GaussianDream client sends], ``observation/wrist_image``, ``observation/state``, ``prompt``).

Servers started with ``gdbench serve`` say so in their metadata; the client then takes the
served policy's requirements from the metadata (refusing a different convention than the
card's) and sends the task at each episode's first query (``gdbench/task``), so the served
policy is reset exactly as it would be in-process.

Failures are errors with a clear message, never silent: the server down (after reconnect
attempts with backoff), a request timing out, garbage or a text frame in reply, a chunk shorter
than the replan interval, the wrong action dimension, NaN.
"""

from __future__ import annotations

import os
import time
from typing import Any

import numpy as np

from gdbench.errors import PolicySetupError
from gdbench.policies.base import PolicyError, Requirements, TaskInfo
from gdbench.policies.conventions import CONVENTIONS, ConventionError, get_convention
from gdbench.policies.wire import MAX_FRAME, WireError, packb, unpackb

TASK_KEY = "gdbench/task"  # the episode's TaskInfo, sent to gdbench servers at its first query
DEFAULT_CAMERAS = {"libero": ("agentview", "robot0_eye_in_hand"),
                   "robocasa": ("robot0_agentview_left", "robot0_agentview_right", "robot0_eye_in_hand"),
                   "gdbench": ()}


class ServerUnavailableError(PolicySetupError):
    """The policy server cannot be reached (refused, timed out, wrong API key, not a websocket server)."""


class RemotePolicyError(PolicyError):
    """The server failed a request: it reported an error, timed out, closed, or answered garbage."""


class RemotePolicy:
    """A policy served over websocket (openpi, GaussianDream, or ``gdbench serve``)."""

    def __init__(
        self,
        convention: str = "",
        host: str = "127.0.0.1",
        port: int = 8000,
        cameras: list[str] | tuple[str, ...] | None = None,
        image_size: int = 256,
        history: list[int] | tuple[int, ...] = (0,),
        replan_every: int = 5,
        action_dim: int = 7,
        api_key_env: str = "",
        connect_timeout: float = 10.0,
        request_timeout: float = 60.0,
        retries: int = 4,
        backoff: float = 0.5,
    ) -> None:
        if not convention:
            raise ValueError(f"the card must name its observation convention (params.convention: one of "
                             f"{', '.join(CONVENTIONS)}): images are oriented by it, so there is no default")
        get_convention(convention)
        if connect_timeout <= 0 or request_timeout <= 0 or retries < 0 or backoff < 0:
            raise ValueError("connect_timeout and request_timeout must be > 0, retries and backoff >= 0")
        self.url = host if host.startswith(("ws://", "wss://")) else f"ws://{host}:{int(port)}"
        self.convention = convention
        self.action_dim = int(action_dim)
        self.connect_timeout, self.request_timeout = float(connect_timeout), float(request_timeout)
        self.retries, self.backoff = int(retries), float(backoff)
        self.api_key = ""
        if api_key_env:
            self.api_key = os.environ.get(api_key_env, "")
            if not self.api_key:
                raise ValueError(f"api_key_env={api_key_env!r}: that environment variable is not set")
        self._ws: Any = None
        self._down = False  # a full reconnect sequence failed: later episodes try once, then fail fast
        self._task: TaskInfo | None = None
        self._task_sent = False
        self.metadata: dict[str, Any] = {}
        self.last_timing: dict[str, Any] = {}
        self._connect()
        served = self.metadata.get("gdbench")
        if isinstance(served, dict):  # a gdbench server: its policy's requirements, the card's convention
            req = served.get("requirements", {})
            if served.get("convention") != convention:
                raise ConventionError(
                    f"{self.url} serves policy {served.get('policy')!r} with observation convention "
                    f"{served.get('convention')!r}, but the card says {convention!r}; set params.convention to "
                    f"{served.get('convention')!r} if that is what the policy was trained on")
            self.requirements = Requirements(
                cameras=tuple(req.get("cameras", ())), image_size=int(req.get("image_size", image_size)),
                depth=bool(req.get("depth", False)), history=tuple(req.get("history", (0,))),
                privileged=bool(req.get("privileged", False)),
                replan_every=int(req.get("replan_every", replan_every)), convention=convention)
            self.action_dim = int(served.get("action_dim", action_dim))
            self._gdbench = True
        else:
            cams = DEFAULT_CAMERAS[convention] if cameras is None else tuple(cameras)
            self.requirements = Requirements(cameras=tuple(cams), image_size=int(image_size),
                                             history=tuple(int(h) for h in history),
                                             replan_every=int(replan_every), convention=convention)
            self._gdbench = False

    # ------------------------------------------------------------------ connection
    def _connect(self) -> None:
        import websockets
        from websockets.sync.client import connect

        attempts = 1 if self._down else self.retries + 1
        delay, last = self.backoff, ""
        for attempt in range(attempts):
            if attempt:
                time.sleep(delay)
                delay = min(2 * delay, 8.0)
            try:
                headers = {"Authorization": f"Api-Key {self.api_key}"} if self.api_key else None
                ws = connect(self.url, compression=None, max_size=MAX_FRAME, additional_headers=headers,
                             open_timeout=self.connect_timeout, close_timeout=1.0)
            except websockets.InvalidStatus as e:
                status = e.response.status_code
                hint = " (wrong or missing API key: set the variable named by params.api_key_env)" \
                    if status in (401, 403) else " (it is serving its maximum of connections)" if status == 503 else ""
                raise ServerUnavailableError(f"policy server {self.url} refused the connection: HTTP {status}{hint}") \
                    from None
            except (OSError, TimeoutError, websockets.InvalidHandshake) as e:
                last = f"{type(e).__name__}: {e}"
                continue
            try:
                first = ws.recv(timeout=self.connect_timeout)
                meta = unpackb(first) if isinstance(first, bytes) else None
            except (TimeoutError, WireError, websockets.ConnectionClosed) as e:
                ws.close()
                raise ServerUnavailableError(f"policy server {self.url} sent no valid metadata frame first "
                                             f"({type(e).__name__}: {e}); is it an openpi-protocol server?") from None
            if not isinstance(meta, dict):
                ws.close()
                raise ServerUnavailableError(f"policy server {self.url} sent {type(first).__name__} instead of its "
                                             f"metadata map; is it an openpi-protocol server?")
            self._ws, self.metadata, self._down = ws, meta, False
            return
        self._down = True
        raise ServerUnavailableError(
            f"cannot reach policy server {self.url} ({attempts} attempt(s)"
            f"{f' with backoff from {self.backoff:g} s' if attempts > 1 else ''}): {last}. Is it running? "
            f"Serve a gdbench policy with `gdbench serve --policy CARD --port PORT`")

    def _drop(self) -> None:
        if self._ws is not None:
            try:
                self._ws.close()
            except Exception:  # noqa: BLE001, S110 - a dead socket has nothing left to close
                pass
        self._ws = None

    # ------------------------------------------------------------------ protocol
    def reset(self, task: TaskInfo) -> None:
        self._task, self._task_sent = task, False
        self.action_dim = task.action_dim  # the suite's action size (a server's is only its default)
        if self._ws is None:
            self._connect()

    def act(self, obs: dict[str, Any]) -> np.ndarray:
        import websockets

        request = dict(obs)
        if self._gdbench and not self._task_sent and self._task is not None:
            request[TASK_KEY] = self._task.to_wire()
        try:
            payload = packb(request)
        except WireError as e:
            raise RemotePolicyError(f"cannot encode the observation for {self.url}: {e}") from None
        for attempt in (0, 1):
            if self._ws is None:
                if self._gdbench and self._task_sent:
                    raise RemotePolicyError(
                        f"lost the connection to {self.url} in the middle of an episode; the served policy's "
                        f"episode state is gone with it, so this episode cannot continue (resume the run)")
                self._connect()
            try:
                self._ws.send(payload)
                reply = self._ws.recv(timeout=self.request_timeout)
                break
            except TimeoutError:
                self._drop()  # a late reply must never be taken for the next request's
                raise RemotePolicyError(f"policy server {self.url} did not answer within {self.request_timeout:g} s "
                                        f"(params.request_timeout)") from None
            except (websockets.ConnectionClosed, OSError) as e:
                self._drop()
                if attempt or (self._gdbench and self._task_sent):
                    raise RemotePolicyError(f"connection to {self.url} lost during a request "
                                            f"({type(e).__name__}: {e})") from None
        self._task_sent = True
        if isinstance(reply, str):
            raise RemotePolicyError(f"policy server {self.url} reported an error:\n{reply.strip()}")
        try:
            msg = unpackb(reply)
        except WireError as e:
            raise RemotePolicyError(f"policy server {self.url} answered garbage: {e}") from None
        if not isinstance(msg, dict) or "actions" not in msg:
            keys = sorted(map(str, msg)) if isinstance(msg, dict) else type(msg).__name__
            raise RemotePolicyError(f"policy server {self.url} replied without 'actions' (got {keys})")
        self.last_timing = {k: msg[k] for k in ("server_timing", "policy_timing") if k in msg}
        return self._check(msg["actions"])

    def _check(self, actions: Any) -> np.ndarray:
        a = np.asarray(actions)
        if a.dtype.kind not in "fiu":
            raise RemotePolicyError(f"policy server {self.url} sent actions of dtype {a.dtype}; expected floats")
        if a.ndim == 1:
            a = a[None]
        if a.ndim != 2 or a.shape[1] != self.action_dim:
            raise RemotePolicyError(f"policy server {self.url} sent actions of shape {a.shape}; expected "
                                    f"(chunk, {self.action_dim}) for this suite's {self.action_dim}-D action")
        if a.shape[0] < self.requirements.replan_every:
            raise RemotePolicyError(
                f"policy server {self.url} sent a chunk of {a.shape[0]} action(s), shorter than the replan "
                f"interval {self.requirements.replan_every} (params.replan_every)")
        if not np.all(np.isfinite(a)):
            raise RemotePolicyError(f"policy server {self.url} sent NaN or inf actions")
        return a

    def close(self) -> None:
        self._drop()
