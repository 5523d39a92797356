"""Policy cards (``policies/*.toml``) and lazily imported adapters.

A card names an ``adapter`` and its ``params``; ``--policy NAME`` finds ``policies/NAME.toml``,
``--policy path/to/card.toml`` reads that file, and ``--policy-arg key=value`` overrides a
parameter (values parsed as TOML: numbers, booleans, strings, lists).
"""

from __future__ import annotations

import importlib
import inspect
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gdbench.paths import policies_dir
from gdbench.suites.errors import GdbenchError, UnknownNameError, choices_text, did_you_mean

ADAPTERS: dict[str, str] = {
    "scripted": "gdbench.policies.scripted:ScriptedExpert",
    "random": "gdbench.policies.scripted:RandomPolicy",
}


class PolicyCardError(GdbenchError):
    """A malformed policy card or a bad ``--policy-arg``."""


@dataclass(frozen=True)
class PolicyCard:
    name: str
    adapter: str
    params: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    path: str = ""

    def with_overrides(self, overrides: dict[str, Any]) -> PolicyCard:
        return PolicyCard(self.name, self.adapter, {**self.params, **overrides}, self.description, self.path)


def available_policies(directory: Path | None = None) -> list[str]:
    return sorted(p.stem for p in (directory or policies_dir()).glob("*.toml"))


def load_card(name_or_path: str, directory: Path | None = None) -> PolicyCard:
    p = Path(name_or_path)
    if p.suffix == ".toml":
        if not p.is_file():
            raise PolicyCardError(f"no such policy card: {p}")
        path = p
    else:
        d = directory or policies_dir()
        path = d / f"{name_or_path}.toml"
        if not path.is_file():
            raise UnknownNameError("policy", name_or_path, available_policies(d))
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise PolicyCardError(f"{path}: not valid TOML: {e}") from None
    pol = data.get("policy")
    if not isinstance(pol, dict):
        raise PolicyCardError(f"{path}: missing [policy] table with name and adapter")
    adapter = pol.get("adapter")
    if adapter not in ADAPTERS:
        raise PolicyCardError(
            f"{path}: field 'policy.adapter': unknown adapter {adapter!r}{did_you_mean(str(adapter), ADAPTERS)}; "
            f"valid adapters: {choices_text(ADAPTERS)}"
        )
    params = data.get("params", {})
    if not isinstance(params, dict):
        raise PolicyCardError(f"{path}: [params] must be a table")
    return PolicyCard(str(pol.get("name", path.stem)), adapter, params, str(pol.get("description", "")), str(path))


def parse_policy_args(args: tuple[str, ...] | list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for a in args:
        key, sep, raw = a.partition("=")
        if not sep or not key.strip():
            raise PolicyCardError(f"--policy-arg {a!r}: expected key=value")
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
        out[key.strip()] = value
    return out


def make_policy(card: PolicyCard, seed: int = 0):
    """Instantiate the card's adapter with its params (imported only now)."""
    module, _, attr = ADAPTERS[card.adapter].partition(":")
    cls = getattr(importlib.import_module(module), attr)
    sig = inspect.signature(cls)
    unknown = [k for k in card.params if k not in sig.parameters]
    if unknown:
        valid = [k for k in sig.parameters if k != "seed"]
        raise PolicyCardError(
            f"policy {card.name!r} (adapter {card.adapter}): unknown parameter(s) {unknown}; valid: {choices_text(valid)}"
        )
    kwargs = dict(card.params)
    if "seed" in sig.parameters:
        kwargs.setdefault("seed", seed)
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as e:
        raise PolicyCardError(
            f"policy {card.name!r} (adapter {card.adapter}) rejected its parameters {card.params}: {e}"
        ) from None
