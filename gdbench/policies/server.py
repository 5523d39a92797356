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

Batching (``max_batch`` > 1, for policies with ``act_batch``): one policy instance serves every
connection; each connection keeps its episode's state (``batch_state(task)`` at each reset), and an
inference thread gathers the queries that arrive within ``max_wait_ms`` of the first (at most
``max_batch``) into one ``act_batch`` call, answering each connection with its own actions (and
``server_timing.batch_size``). A failed batch is retried one query at a time, so a malformed
request fails alone. Inference never runs on a connection's thread: pings and other
connections go on while the model computes.

Without batching each connection gets its own policy instance (a policy holds per-episode state). A request
carrying ``gdbench/task`` resets it with that task (what gdbench's remote client sends at each
episode's first query); a client that never sends one (e.g. ``openpi_client``) gets a reset with
the request's prompt at its first request and whenever the prompt changes.
"""

from __future__ import annotations

import hmac
import http
import queue
import re
import sys
import threading
import time
import traceback
from collections.abc import Callable
from typing import Any

from gdbench.errors import PolicySetupError
from gdbench.policies.base import Policy, PolicyError, TaskInfo, check_actions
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


class _Query:
    __slots__ = ("batch", "done", "error", "obs", "result", "state", "task")

    def __init__(self, obs: dict[str, Any], task: TaskInfo, state: Any) -> None:
        self.obs, self.task, self.state = obs, task, state
        self.done = threading.Event()
        self.result: Any = None
        self.error: BaseException | None = None
        self.batch = 0


class Batcher:
    """The inference thread of a batching server: queries from many connections, one ``act_batch``."""

    def __init__(self, policy: Any, max_batch: int, max_wait_s: float) -> None:
        self.policy, self.max_batch, self.max_wait_s = policy, int(max_batch), float(max_wait_s)
        self.queue: queue.Queue[_Query | None] = queue.Queue()
        self.thread = threading.Thread(target=self._loop, name="gdbench-batcher", daemon=True)
        self.thread.start()

    def ask(self, obs: dict[str, Any], task: TaskInfo, state: Any) -> tuple[Any, int]:
        """One query, answered by the next batch: (actions, batch size); the policy's error re-raised."""
        q = _Query(obs, task, state)
        self.queue.put(q)
        q.done.wait()
        if q.error is not None:
            raise q.error
        return q.result, q.batch

    def _loop(self) -> None:
        while True:
            first = self.queue.get()
            if first is None:
                return
            batch = [first]
            deadline = time.monotonic() + self.max_wait_s
            stop = False
            while len(batch) < self.max_batch:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                try:
                    item = self.queue.get(timeout=left)
                except queue.Empty:
                    break
                if item is None:
                    stop = True
                    break
                batch.append(item)
            self._run(batch)
            if stop:
                return

    def _run(self, batch: list[_Query]) -> None:
        try:
            outs = self.policy.act_batch([q.obs for q in batch], [q.task for q in batch], [q.state for q in batch])
            if len(outs) != len(batch):
                raise PolicyError(f"act_batch answered {len(outs)} queries of {len(batch)}")
        except Exception:  # noqa: BLE001 - one query at a time, so a bad request fails alone
            if len(batch) > 1:
                for q in batch:
                    self._run([q])
                return
            q = batch[0]
            q.error = sys.exc_info()[1]
            q.done.set()
            return
        for q, out in zip(batch, outs, strict=True):
            q.result, q.batch = out, len(batch)
            q.done.set()

    def close(self) -> None:
        """Stop the inference thread; a query still waiting gets an error instead of waiting forever."""
        self.queue.put(None)
        self.thread.join(timeout=5)
        while True:
            try:
                q = self.queue.get_nowait()
            except queue.Empty:
                return
            if q is not None:
                q.error = PolicyError("the server is shutting down")
                q.done.set()


class PolicyServer:
    """A websocket server around a policy factory (one policy per connection, or one batching policy)."""

    def __init__(self, make: Callable[[], Policy], name: str, adapter: str, host: str = "127.0.0.1",
                 port: int = 8000, api_key: str = "", action_dim: int = 7, max_frame: int = MAX_FRAME,
                 max_connections: int = MAX_CONNECTIONS, max_batch: int = 1, max_wait_ms: float = 5.0) -> None:
        from websockets.sync.server import serve

        if max_frame <= 0 or max_connections <= 0 or max_batch <= 0 or max_wait_ms < 0:
            raise ValueError(f"max_frame, max_connections and max_batch must be positive and max_wait_ms not "
                             f"negative, got {max_frame}, {max_connections}, {max_batch}, {max_wait_ms}")
        self.make, self.name, self.adapter = make, name, adapter
        self.api_key, self.action_dim = api_key, action_dim
        self.max_frame, self.max_connections = int(max_frame), int(max_connections)
        probe = make()  # fails now (bad card, missing weights) rather than at the first client
        self.requirements = probe.requirements
        self.batcher: Batcher | None = None
        if max_batch > 1:
            if not (callable(getattr(probe, "act_batch", None)) and callable(getattr(probe, "batch_state", None))):
                probe.close()
                raise PolicySetupError(f"policy {name!r} ({adapter}) has no act_batch and batch_state, so its "
                                       f"queries cannot be batched; serve it without --max-batch")
            self.batcher = Batcher(probe, max_batch, max_wait_ms / 1000.0)  # the one shared instance
        else:
            probe.close()
        self.requests = 0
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
                return connection.respond(http.HTTPStatus.SERVICE_UNAVAILABLE,
                                          f"the server has its maximum of {self.max_connections} connections; "
                                          f"try again later\n")
        return None

    def _handle(self, ws: Any) -> None:
        from websockets import ConnectionClosed

        policy: Policy | None = None
        prompt: str | None = None
        dim = self.action_dim  # until a gdbench client says which suite's action it needs
        episode: tuple[TaskInfo, Any] | None = None  # batching: the connection's task and episode state
        with self._lock:
            self._live.add(ws)
        try:
            ws.send(packb(self.metadata()))
            if self.batcher is None:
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
                    started: TaskInfo | None = None
                    if task is not None:
                        started = TaskInfo.from_wire(task)
                        dim = started.action_dim  # the client's suite decides the action size
                        prompt = str(obs.get("prompt", obs.get("instruction", "")))
                    else:
                        p = str(obs.get("prompt", obs.get("instruction", "")))
                        if p != prompt:  # a client that sends no task: a new prompt starts a new episode
                            started = TaskInfo("", "", p, ())
                            prompt = p
                    if self.batcher is None:
                        assert policy is not None
                        if started is not None:
                            policy.reset(started)
                        actions, size = check_actions(policy.act(obs), dim), 1
                    else:
                        if started is not None:
                            episode = (started, self.batcher.policy.batch_state(started))
                        assert episode is not None
                        raw, size = self.batcher.ask(obs, *episode)
                        actions = check_actions(raw, dim)
                except Exception as e:  # noqa: BLE001 - the client gets the error as a text frame
                    # the log keeps the traceback of a policy's failure; a malformed frame gets one line
                    detail = error_line(e) if isinstance(e, WireError) else traceback.format_exc(limit=8)
                    print(f"gdbench serve: a request failed: {detail}", file=sys.stderr, flush=True)
                    ws.send(error_line(e))
                    continue
                infer_ms = 1000 * (time.perf_counter() - t0)
                with self._lock:
                    self.requests += 1
                timing = {"infer_ms": infer_ms} if self.batcher is None else {"infer_ms": infer_ms, "batch_size": size}
                ws.send(packb({"actions": actions, "server_timing": timing}))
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
        if self.batcher is not None:
            self.batcher.close()
            self.batcher.policy.close()
