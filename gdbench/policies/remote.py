"""The remote adapter: a client of the openpi / GaussianDream websocket policy-server protocol.

It speaks the protocol of docs/protocols.md section 1 exactly: connect (no compression, no size
limit, optional ``Authorization: Api-Key <key>`` header), read the server's metadata frame,
then one msgpack-numpy request per query and one reply with ``actions``; a text frame in reply
is a server error. Observations arrive already encoded by the card's convention (``libero``:
``observation/image`` [a ``T x H x W x 3`` stack when the card asks for frame history, as the
GaussianDream client sends], ``observation/wrist_image``, ``observation/state``, ``prompt``).

Servers started with ``gdbench serve`` say so in their metadata; the client then takes the
served policy's requirements from the metadata (refusing a different convention than the
card's) and sends the task (``gdbench/task``) with each episode's ``episode_start`` control frame,
or with its first query to a gdbench server that takes no control frames, so the served policy is
reset exactly as it would be in-process.

Episode boundaries (openpi's control frames): ``reset`` sends ``{"__ctrl__": "episode_start",
"__experiment__", "__task__", "__episode_id__"}`` and ``end_episode(success)`` sends ``{"__ctrl__":
"episode_end", "__success__"}``, each waiting for its ``{"__ack__": ...}``. They are never queries.
Whether a server takes them is known once: a gdbench server lists them in its metadata
(``gdbench.controls``; an older one lists none and gets none); any other server is asked with the first
``episode_start``, and one that answers it with anything but an ``__ack__`` (an error frame, actions,
garbage, no answer within ``request_timeout``, a closed connection) is sent no more control frames
by this client (noted once on stderr; a dropped connection is made again before the next query). A
control frame that fails never fails the episode.

Timing: each reply's ``server_timing.infer_ms`` (the server's own time for the query: the model and
its pre/post-processing) is kept as ``last_infer_ms`` (``None`` if the reply had none), so a run can
record model time beside the client's round-trip time (the rest is network and encoding).

Failures are errors with a clear message, never silent: the server down (after reconnect
attempts with backoff), a request timing out, garbage or a text frame in reply, a chunk shorter
than the replan interval, the wrong action dimension, NaN.
"""

from __future__ import annotations

import math
import os
import sys
import time
from typing import Any
from urllib.parse import urlparse

import numpy as np

from gdbench.errors import PolicySetupError
from gdbench.fingerprint import fingerprint_text, served_fingerprint
from gdbench.policies.base import PolicyError, Requirements, TaskInfo
from gdbench.policies.conventions import CONVENTIONS, ConventionError, get_convention
from gdbench.policies.wire import MAX_FRAME, WireError, packb, unpackb

TASK_KEY = "gdbench/task"  # the episode's TaskInfo, sent to gdbench servers at its start
CTRL_KEY = "__ctrl__"  # names a control frame (openpi's episode boundaries): never an observation
ACK_KEY = "__ack__"  # a control frame's reply: its name, or "ignored" for a control the server does not know
CONTROLS = ("episode_start", "episode_end")
SERVERS = ("gdbench", "openpi")  # what serves a card (params.server): what to start when it is down
DEFAULT_CAMERAS = {"libero": ("agentview", "robot0_eye_in_hand"),
                   "robocasa": ("robot0_agentview_left", "robot0_agentview_right", "robot0_eye_in_hand"),
                   "gdbench": ()}


class ServerUnavailableError(PolicySetupError):
    """The policy server cannot be reached (refused, timed out, wrong API key, not a websocket server)."""


class ServedPolicyChangedError(PolicySetupError):
    """The server behind the address now serves another policy than the one this run's episodes ran."""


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
        experiment: str = "",
        server: str = "gdbench",
    ) -> None:
        if not convention:
            raise ValueError(f"the card must name its observation convention (params.convention: one of "
                             f"{', '.join(CONVENTIONS)}): images are oriented by it, so there is no default")
        get_convention(convention)
        if server not in SERVERS:
            raise ValueError(f"server must be one of {', '.join(SERVERS)} (what serves the card), got {server!r}")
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
        self.experiment, self.server = str(experiment), server
        self._ws: Any = None
        self._down = False  # a full reconnect sequence failed: later episodes try once, then fail fast
        self._task: TaskInfo | None = None
        self._told: Any = None  # the connection whose server has this episode's task (gdbench servers)
        self._queried = False  # a query of this episode was answered
        self._gdbench = False
        self._controls: bool | None = None  # does the server take control frames (None: not known yet)
        self.metadata: dict[str, Any] = {}
        self.fingerprint: dict[str, str] | None = None  # what the first connection's server said it serves
        self.last_timing: dict[str, Any] = {}
        self.last_infer_ms: float | None = None  # the server's time for the last query, as it reported it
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
        else:
            cams = DEFAULT_CAMERAS[convention] if cameras is None else tuple(cameras)
            self.requirements = Requirements(cameras=tuple(cams), image_size=int(image_size),
                                             history=tuple(int(h) for h in history),
                                             replan_every=int(replan_every), convention=convention)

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
            now = served_fingerprint(meta)
            if self.fingerprint is not None and now != self.fingerprint:
                ws.close()  # a restart with another checkpoint behind the same address: never pooled
                raise ServedPolicyChangedError(
                    f"policy server {self.url} now serves another policy ({fingerprint_text(now)}) than the one "
                    f"this run connected to ({fingerprint_text(self.fingerprint)}); its episodes would mix two "
                    f"policies: restore that server, or start a new run")
            self.fingerprint = now
            self._ws, self.metadata, self._down = ws, meta, False
            served = meta.get("gdbench")
            self._gdbench = isinstance(served, dict)
            if self._gdbench:  # a gdbench server says which controls it takes (an older one: none)
                listed = served.get("controls")
                self._controls = isinstance(listed, list) and "episode_start" in listed
            return
        self._down = True
        raise ServerUnavailableError(
            f"cannot reach policy server {self.url} ({attempts} attempt(s)"
            f"{f' with backoff from {self.backoff:g} s' if attempts > 1 else ''}): {last}. Is it running? "
            f"{self._start_hint()}")

    def _start_hint(self) -> str:
        """How to start the kind of server the card names (params.server)."""
        port = urlparse(self.url).port or 8000
        if self.server == "openpi":
            return (f"Start openpi's policy server on that machine, in an openpi checkout: `uv run "
                    f"scripts/serve_policy.py --port {port} policy:checkpoint --policy.config=CONFIG "
                    f"--policy.dir=CHECKPOINT` (CONFIG e.g. pi0_libero or pi05_libero; `--env LIBERO` alone "
                    f"serves pi05_libero)")
        return f"Serve a gdbench policy with `gdbench serve --policy CARD --port {port}`"

    def _drop(self) -> None:
        if self._ws is not None:
            try:
                self._ws.close()
            except Exception:  # noqa: BLE001, S110 - a dead socket has nothing left to close
                pass
        self._ws = None

    # ------------------------------------------------------------------ protocol
    def reset(self, task: TaskInfo) -> None:
        self._task, self._told, self._queried = task, None, False
        self.action_dim = task.action_dim  # the suite's action size (a server's is only its default)
        if self._ws is None:
            self._connect()
        frame: dict[str, Any] = {CTRL_KEY: "episode_start", "__experiment__": self.experiment or task.suite,
                                 "__task__": task.instruction, "__episode_id__": episode_id(task)}
        if self._gdbench:
            frame[TASK_KEY] = task.to_wire()
        ack = self._control(frame)
        if self._gdbench and ack is not None and ack.get(ACK_KEY) == "episode_start":
            self._told = self._ws  # the server reset its policy with the task: no need to send it again

    def end_episode(self, success: bool) -> None:
        """Tell the server the episode ended (``episode_end``); never raises, never reconnects for it."""
        if self._task is not None and self._ws is not None:
            self._control({CTRL_KEY: "episode_end", "__success__": bool(success)})

    def _control(self, frame: dict[str, Any]) -> dict[str, Any] | None:
        """Send a control frame and return its ``__ack__`` reply; ``None`` if it was not acknowledged (a
        server that does not take control frames is then sent no more; see the module docstring)."""
        import websockets

        if self._controls is False or self._ws is None:
            return None
        name = frame[CTRL_KEY]
        try:
            self._ws.send(packb(frame))
            reply = self._ws.recv(timeout=self.request_timeout)
        except TimeoutError:
            self._drop()  # a late reply must never be taken for the next request's
            why = f"did not answer within {self.request_timeout:g} s"
        except (websockets.ConnectionClosed, OSError):
            self._drop()
            why = "closed the connection"
        else:
            msg: Any = None
            if isinstance(reply, bytes):
                try:
                    msg = unpackb(reply)
                except WireError:
                    pass
            if isinstance(msg, dict) and ACK_KEY in msg:
                self._controls = True
                return msg
            if isinstance(reply, str):
                last = reply.strip().splitlines()[-1].strip() if reply.strip() else ""
                why = f"answered with an error frame: {last[:200]}" if last else "answered with an error frame"
            else:
                why = "answered as if it were an observation" if isinstance(msg, dict) else "answered garbage"
            if isinstance(reply, str) and not self._gdbench:
                self._drop()  # an openpi server closes its connection after an error frame
        if self._gdbench:  # it lists the controls: this one failed (the episode's first query says why)
            return None
        self._controls = False
        print(f"gdbench: note: policy server {self.url} does not take control frames ({name}: it {why}); "
              f"episode boundaries are not sent to it", file=sys.stderr, flush=True)
        return None

    def act(self, obs: dict[str, Any]) -> np.ndarray:
        import websockets

        request = dict(obs)
        self.last_infer_ms = None
        payload, told = None, False
        for attempt in (0, 1):
            if self._ws is None:
                if self._gdbench and self._queried:
                    raise RemotePolicyError(
                        f"lost the connection to {self.url} in the middle of an episode; the served policy's "
                        f"episode state is gone with it, so this episode cannot continue (resume the run)")
                self._connect()
            tell = self._gdbench and self._task is not None and self._told is not self._ws
            if payload is None or tell != told:
                payload, told = self._encode(request, tell), tell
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
                if attempt or (self._gdbench and self._queried):
                    raise RemotePolicyError(f"connection to {self.url} lost during a request "
                                            f"({type(e).__name__}: {e})") from None
        self._told, self._queried = self._ws, True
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
        self.last_infer_ms = _infer_ms(msg.get("server_timing"))
        return self._check(msg["actions"])

    def _encode(self, request: dict[str, Any], tell: bool) -> bytes:
        if tell:
            assert self._task is not None
            request = {**request, TASK_KEY: self._task.to_wire()}
        try:
            return packb(request)
        except WireError as e:
            raise RemotePolicyError(f"cannot encode the observation for {self.url}: {e}") from None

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


def episode_id(task: TaskInfo) -> str:
    """The ``__episode_id__`` of an episode: ``suite/task/trial``, the same on every run and resume."""
    return f"{task.suite}/{task.task}/{task.trial}"


def _infer_ms(timing: Any) -> float | None:
    """``server_timing.infer_ms`` of a reply, if it is a finite, non-negative number."""
    ms = timing.get("infer_ms") if isinstance(timing, dict) else None
    if isinstance(ms, bool) or not isinstance(ms, (int, float, np.integer, np.floating)):
        return None
    ms = float(ms)
    return ms if math.isfinite(ms) and ms >= 0 else None
