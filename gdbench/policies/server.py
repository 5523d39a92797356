"""``gdbench serve``: any gdbench policy behind the openpi / GaussianDream websocket protocol.

One GPU machine serves, many CPU machines evaluate with the ``remote`` adapter (or any openpi
client). The protocol is docs/protocols.md section 1: the first frame is the metadata map, then one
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
episode's first query when the server does not take control frames); a client that never sends one
and no control frames (e.g. ``openpi_client`` 0.1) gets a reset with the request's prompt at its first
request and whenever the prompt changes.

Control frames (current openpi clients, and gdbench's remote client): a request map with ``__ctrl__``
is no observation and never reaches the policy's ``act`` or the batch; it is answered with
``{"__ack__": name}``. ``episode_start`` (``__experiment__``, ``__task__``, ``__episode_id__``; from
gdbench's client also ``gdbench/task``) resets the connection's policy (batching: its episode
state) with that task, or with ``__task__`` as the task and instruction; from then on the connection's
episodes are bounded by control frames, so a prompt change no longer resets (the first observation's
prompt, if it differs from ``__task__``, is the instruction the policy is reset with once more before it
acts). ``episode_end`` (``__success__``) is passed to the served policy's optional
``end_episode(success)`` (without batching). Any other control is answered ``{"__ack__": "ignored"}``.
The metadata lists the controls served (``gdbench.controls``), so gdbench's client knows without asking.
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
from gdbench.policies.remote import ACK_KEY, CONTROLS, CTRL_KEY, TASK_KEY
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
        identity = getattr(probe, "identity", "")  # what it runs (a checkpoint's variant-step), for run labels
        self.identity = identity if isinstance(identity, str) else ""
        record = getattr(probe, "checkpoint", None)  # the weights' hash, where the policy knows it (LeRobot)
        sha = record.get("weights_sha256") if isinstance(record, dict) else None
        self.weights_sha256 = sha if isinstance(sha, str) else ""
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
            "gdbench": {"version": served_by, "policy": self.name, "identity": self.identity,
                        "weights_sha256": self.weights_sha256,
                        "adapter": self.adapter, "convention": req.convention, "action_dim": self.action_dim,
                        "controls": list(CONTROLS),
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

        session: _Session | None = None
        with self._lock:
            self._live.add(ws)
        try:
            ws.send(packb(self.metadata()))
            session = _Session(self)
            for frame in ws:
                if isinstance(frame, str):
                    ws.send("gdbench serve: expected a binary msgpack frame, got a text frame")
                    continue
                t0 = time.perf_counter()
                try:
                    msg = unpackb(frame)
                    if not isinstance(msg, dict):
                        raise WireError(f"expected a map of observations, got {type(msg).__name__}")
                    if CTRL_KEY in msg:  # an episode boundary or another control: no query
                        ws.send(packb(session.control(msg)))
                        continue
                    actions, size = session.query(msg)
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
            if session is not None:
                session.close()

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


class _Session:
    """One connection's episode: its policy (or, batching, its episode state in the shared one), the
    action size its client's suite needs, and how its episodes are bounded (control frames, tasks, or
    prompt changes)."""

    def __init__(self, server: PolicyServer) -> None:
        self.server, self.batcher = server, server.batcher
        self.policy: Policy | None = server.make() if self.batcher is None else None
        self.dim = server.action_dim  # until a gdbench client says which suite's action it needs
        self.prompt: str | None = None
        self.episode: tuple[TaskInfo, Any] | None = None  # batching: the connection's task and episode state
        self.bounded = False  # the client sends episode_start: prompt changes start no episode
        self.adopt: TaskInfo | None = None  # episode_start without a task: the first prompt may name it

    def start(self, task: TaskInfo, told: bool = False) -> None:
        """A new episode of ``task``: the policy reset (batching: a fresh episode state). ``told``: the
        task came from a gdbench client (``gdbench/task``), whose suite decides the action size."""
        if told:
            self.dim = task.action_dim
        if self.batcher is None:
            assert self.policy is not None
            self.policy.reset(task)
        else:
            self.episode = (task, self.batcher.policy.batch_state(task))

    def control(self, msg: dict[str, Any]) -> dict[str, Any]:
        """The reply to a control frame (never a query, never counted as a request)."""
        name = msg.get(CTRL_KEY)
        if name == "episode_start":
            wire = msg.get(TASK_KEY)
            said = msg.get("__task__")
            said = "" if said is None else str(said)
            task = TaskInfo.from_wire(wire) if wire is not None else TaskInfo("", said, said, ())
            self.bounded, self.prompt, self.adopt = True, task.instruction, None if wire is not None else task
            self.start(task, told=wire is not None)
        elif name == "episode_end":
            end = getattr(self.policy, "end_episode", None)
            if callable(end):
                end(bool(msg.get("__success__", False)))
        else:
            return {ACK_KEY: "ignored"}
        return {ACK_KEY: name}

    def query(self, obs: dict[str, Any]) -> tuple[Any, int]:
        """A request's actions (checked) and the size of the batch that computed them."""
        wire = obs.pop(TASK_KEY, None)
        p = str(obs.get("prompt", obs.get("instruction", "")))
        if wire is not None:
            self.adopt = None
            self.start(TaskInfo.from_wire(wire), told=True)
        elif self.adopt is not None:  # the first observation after an episode_start without a task
            task, self.adopt = self.adopt, None
            if p and p != task.instruction:
                self.start(TaskInfo(task.suite, task.task, p, ()))
        elif (not self.bounded and p != self.prompt) or (self.batcher is not None and self.episode is None):
            # no task and no boundaries: a new prompt starts a new episode (so does a batching query
            # whose episode_start failed to start one)
            self.start(TaskInfo("", "", p, ()))
        self.prompt = p
        if self.batcher is None:
            assert self.policy is not None
            return check_actions(self.policy.act(obs), self.dim), 1
        assert self.episode is not None
        raw, size = self.batcher.ask(obs, *self.episode)
        return check_actions(raw, self.dim), size

    def close(self) -> None:
        if self.policy is not None:
            self.policy.close()
