"""``gdbench serve``: any gdbench policy behind the openpi / GaussianDream websocket protocol.

One GPU machine serves, many CPU machines evaluate with the ``remote`` adapter (or any openpi
client). The protocol is PROTOCOLS.md section 4: the first frame is the metadata map, then one
msgpack-numpy request per query and one reply ``{"actions": chunk x action_dim, "server_timing":
{"infer_ms": ...}}``; a failed request gets a text frame with the error and the connection stays
open. ``GET /healthz`` answers 200 ``OK``. With an API key every connection must send
``Authorization: Api-Key <key>`` (401 otherwise).

Limits: a frame larger than ``max_frame`` bytes (default 16 MiB, several times the largest
convention's request) closes its connection with code 1009 and a reason naming the limit, before
the frame is buffered whole; at most ``max_connections`` connections are served at once (more get
HTTP 503). A failed request's error frame is one line (the error's type and message, any file
path cut to its name); its traceback goes only to the server's own log (stderr).

Each connection gets its own policy instance (a policy holds per-episode state). A request
carrying ``gdbench/task`` resets it with that task (what gdbench's remote client sends at each
episode's first query); a client that never sends one (e.g. ``openpi_client``) gets a reset with
the request's prompt at its first request and whenever the prompt changes.
"""

from __future__ import annotations

import hmac
import http
import re
import sys
import threading
import time
import traceback
from collections.abc import Callable
from typing import Any

from gdbench.policies.base import Policy, TaskInfo, check_actions
from gdbench.policies.remote import TASK_KEY
from gdbench.policies.wire import MAX_FRAME, WireError, packb, unpackb

MAX_CONNECTIONS = 64
_PATH = re.compile(r"(?:[A-Za-z]:)?(?:[\\/][^\s\\/:'\"]+){2,}")  # an absolute or nested file path


def error_line(e: BaseException, limit: int = 400) -> str:
    """A request's error as the client sees it: one line, type and message, file paths cut to their
    last part (a client learns nothing about the server's installation)."""
    text = " ".join(str(e).split())
    text = _PATH.sub(lambda m: re.split(r"[\\/]", m.group(0))[-1], text)
    if len(text) > limit:
        text = text[:limit] + " ..."
    return f"gdbench serve: {type(e).__name__}: {text}"


class PolicyServer:
    """A websocket server around a policy factory (one policy per connection)."""

    def __init__(self, make: Callable[[], Policy], name: str, adapter: str, host: str = "127.0.0.1",
                 port: int = 8000, api_key: str = "", action_dim: int = 7, max_frame: int = MAX_FRAME,
                 max_connections: int = MAX_CONNECTIONS) -> None:
        from websockets.sync.server import serve

        if max_frame <= 0 or max_connections <= 0:
            raise ValueError(f"max_frame and max_connections must be positive, got {max_frame}, {max_connections}")
        self.make, self.name, self.adapter = make, name, adapter
        self.api_key, self.action_dim = api_key, action_dim
        self.max_frame, self.max_connections = int(max_frame), int(max_connections)
        probe = make()  # fails now (bad card, missing weights) rather than at the first client
        self.requirements = probe.requirements
        probe.close()
        self.requests = 0
        self.refused = 0  # connections refused at the limit
        self._lock = threading.Lock()
        self._live: set[Any] = set()  # open connections, closed at shutdown
        self._server = serve(self._handle, host, port, compression=None, max_size=self.max_frame,
                             process_request=self._process_request)
        self.host, self.port = self._server.socket.getsockname()[:2]

    def metadata(self) -> dict[str, Any]:
        from importlib.metadata import PackageNotFoundError, version

        try:
            served_by = version("gdbench")
        except PackageNotFoundError:  # a source tree that is not installed
            served_by = "0.1.0"
        req = self.requirements
        return {
            "gdbench": {"version": served_by, "policy": self.name,
                        "adapter": self.adapter, "convention": req.convention, "action_dim": self.action_dim,
                        "requirements": {"cameras": list(req.cameras), "image_size": req.image_size,
                                         "depth": req.depth, "history": list(req.history),
                                         "privileged": req.privileged, "replan_every": req.replan_every}},
        }

    def _process_request(self, connection: Any, request: Any) -> Any:
        if request.path.split("?")[0] == "/healthz":
            return connection.respond(http.HTTPStatus.OK, "OK\n")
        if self.api_key:
            given = request.headers.get("Authorization", "")
            if not hmac.compare_digest(given.encode(), f"Api-Key {self.api_key}".encode()):
                return connection.respond(http.HTTPStatus.UNAUTHORIZED, "missing or wrong API key\n")
        with self._lock:
            if len(self._live) >= self.max_connections:
                self.refused += 1
                return connection.respond(http.HTTPStatus.SERVICE_UNAVAILABLE,
                                          f"the server has its maximum of {self.max_connections} connections; "
                                          f"try again later\n")
        return None

    def _handle(self, ws: Any) -> None:
        from websockets import ConnectionClosed

        policy: Policy | None = None
        prompt: str | None = None
        dim = self.action_dim  # until a gdbench client says which suite's action it needs
        with self._lock:
            self._live.add(ws)
        try:
            ws.send(packb(self.metadata()))
            policy = self.make()
            for frame in ws:
                if isinstance(frame, str):
                    ws.send("gdbench serve: expected a binary msgpack frame, got a text frame")
                    continue
                t0 = time.perf_counter()
                try:
                    obs = unpackb(frame)
                    if not isinstance(obs, dict):
                        raise WireError(f"expected a map of observations, got {type(obs).__name__}")
                    task = obs.pop(TASK_KEY, None)
                    if task is not None:
                        info = TaskInfo.from_wire(task)
                        dim = info.action_dim  # the client's suite decides the action size
                        policy.reset(info)
                        prompt = str(obs.get("prompt", obs.get("instruction", "")))
                    else:
                        p = str(obs.get("prompt", obs.get("instruction", "")))
                        if p != prompt:  # a client that sends no task: a new prompt starts a new episode
                            policy.reset(TaskInfo("", "", p, ()))
                            prompt = p
                    actions = check_actions(policy.act(obs), dim)
                except Exception as e:  # noqa: BLE001 - the client gets the error as a text frame
                    # the log keeps the traceback of a policy's failure; a malformed frame gets one line
                    detail = error_line(e) if isinstance(e, WireError) else traceback.format_exc(limit=8)
                    print(f"gdbench serve: a request failed: {detail}", file=sys.stderr, flush=True)
                    ws.send(error_line(e))
                    continue
                infer_ms = 1000 * (time.perf_counter() - t0)
                with self._lock:
                    self.requests += 1
                ws.send(packb({"actions": actions, "server_timing": {"infer_ms": infer_ms}}))
        except ConnectionClosed:
            pass
        finally:
            with self._lock:
                self._live.discard(ws)
            if policy is not None:
                policy.close()

    def serve_forever(self) -> None:
        self._server.serve_forever()

    def shutdown(self) -> None:
        """Stop accepting connections and close the open ones (their clients see the server go)."""
        self._server.shutdown()
        with self._lock:
            live = list(self._live)
        for ws in live:
            ws.close(1001, "server shutting down")
