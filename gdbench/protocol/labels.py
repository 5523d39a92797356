"""A run's row label in tables, and what tells the policies of two runs apart.

A run's label is decided when the run is created and stored in ``run.json`` (``config.policy``),
so a resumed run keeps it. It is ``--label`` when one is given, else :func:`default_label`:

- a policy with weights: the card's name, ``@``, what the policy says it runs (its ``identity``:
  a native GaussianDream checkpoint's variant and step, ``gaussiandream-native@full-2500``), else
  the name of its ``checkpoint`` folder (``gaussiandream-native@gd-full``);
- a served policy (the ``remote`` adapter): the served policy's name as the server's metadata
  gives it (``gdbench serve`` does), else the card's, then ``@`` what it runs when the metadata says
  (a served checkpoint's variant-step), ``@`` the server's address
  (``gaussiandream-native@full-2500@127.0.0.1:8000``, ``pi05@gpu-box:8000``, ``remote@127.0.0.1:8000``);
- any other policy: the card's name (``scripted``).

What the policy said of itself is stored beside the label (``config.policy_identity``; for a
served policy ``config.policy_server``: the server's address and its metadata), so reports can use
it. Two runs may still share a label with different policies (runs written before labels said more,
the same ``--label`` given twice): :func:`policy_distinctions` is what tells them apart; reports then
give each its own row (:mod:`gdbench.report.load`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import PurePath
from typing import Any

from gdbench.fingerprint import served_fingerprint
from gdbench.protocol.config import RunConfig

# Card parameters that change how a policy runs, never what it does: not a difference between runs.
RUNTIME_PARAMS = frozenset({"threads", "request_timeout", "connect_timeout", "retries", "backoff", "api_key_env"})
MISSING = "unrecorded"  # a distinction one run records and another does not


def policy_identity(policy: Any) -> str:
    """What a built policy says it runs (its optional ``identity`` string; "" for none)."""
    identity = getattr(policy, "identity", "")
    return identity if isinstance(identity, str) else ""


def checkpoint_record(policy: Any) -> dict[str, Any]:
    """What a built policy says of the weights it loaded (its optional ``checkpoint`` dict: a LeRobot
    checkpoint's type, weights sha256, folder and versions), JSON-safe; ``{}`` for none."""
    record = getattr(policy, "checkpoint", None)
    return _plain(record) if isinstance(record, dict) else {}


def server_record(policy: Any) -> dict[str, Any]:
    """For a policy served over the network (one with a ``url`` and the server's ``metadata``, as the
    remote adapter keeps them): ``{"url", "metadata"}`` as JSON-safe values; ``{}`` for any other."""
    url, metadata = getattr(policy, "url", None), getattr(policy, "metadata", None)
    if not isinstance(url, str) or not isinstance(metadata, dict):
        return {}
    return {"url": url, "metadata": _plain(metadata), "verifiable": bool(served_fingerprint(metadata))}


def _served(server: Mapping[str, Any], key: str) -> str:
    """A string field of the served policy's part of a server's metadata (``gdbench serve`` gives
    ``policy`` and ``identity``); "" when the server says nothing of it."""
    served = (server.get("metadata") or {}).get("gdbench")
    value = served.get(key) if isinstance(served, dict) else None
    return value if isinstance(value, str) else ""


def served_policy(server: Mapping[str, Any]) -> str:
    """The served policy's name in a server's metadata."""
    return _served(server, "policy")


def served_identity(server: Mapping[str, Any]) -> str:
    """What the served policy runs (a checkpoint's variant-step), as the server's metadata says."""
    return _served(server, "identity")


def address(url: str) -> str:
    """A server's address as labels show it: ``ws://gpu-box:8000`` -> ``gpu-box:8000``."""
    return url.removeprefix("ws://").rstrip("/")


def default_label(card: str, params: Mapping[str, Any], identity: str = "",
                  server: Mapping[str, Any] | None = None) -> str:
    """The row label of a run of card ``card`` (see the module's docstring for the scheme)."""
    if server and server.get("url"):
        served = served_policy(server) or card
        identity = served_identity(server)
        return f"{served}{f'@{identity}' if identity else ''}@{address(str(server['url']))}"
    if identity:
        return f"{card}@{identity}"
    checkpoint = params.get("checkpoint")
    if isinstance(checkpoint, str) and PurePath(checkpoint).name:
        return f"{card}@{PurePath(checkpoint).name}"
    return card


def policy_distinctions(cfg: RunConfig) -> dict[str, str]:
    """What decides which policy a run evaluated, as text by name: its adapter, parameters (not the
    runtime ones), seed, what it said it runs and the served policy. Runs whose distinctions are equal
    ran the same policy."""
    out = {"adapter": cfg.policy_adapter, "seed": str(cfg.policy_seed)}
    out |= {k: _text(v) for k, v in sorted(cfg.policy_params.items()) if k not in RUNTIME_PARAMS}
    if cfg.policy_identity:
        out["identity"] = cfg.policy_identity
    if cfg.policy_server and served_policy(cfg.policy_server):
        out["served"] = served_policy(cfg.policy_server)
    if cfg.policy_server and served_identity(cfg.policy_server):
        out["served_identity"] = served_identity(cfg.policy_server)
    return out


def differing(distinctions: list[Mapping[str, str]]) -> list[str]:
    """The names whose values are not the same in all of ``distinctions`` (in first-seen order)."""
    names = list(dict.fromkeys(k for d in distinctions for k in d))
    return [k for k in names if len({d.get(k, MISSING) for d in distinctions}) > 1]


def _text(value: Any) -> str:
    return value if isinstance(value, str) else json.dumps(value, sort_keys=True, default=str)


def _plain(value: Any, depth: int = 0) -> Any:
    """``value`` as JSON can hold it: short strings, finite numbers, small maps and lists (anything
    else, an array or a large list, by its type's name)."""
    if value is None or isinstance(value, bool | int):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else str(value)
    if isinstance(value, str):
        return value[:200]
    if depth < 4 and isinstance(value, dict) and len(value) <= 64:
        return {str(k): _plain(v, depth + 1) for k, v in value.items()}
    if depth < 4 and isinstance(value, list | tuple) and len(value) <= 64:
        return [_plain(v, depth + 1) for v in value]
    return f"<{type(value).__name__}>"
