"""Policy cards (``policies/*.toml``) and lazily imported adapters.

A card names an ``adapter`` and its ``params``; ``--policy NAME`` finds ``policies/NAME.toml``,
``--policy path/to/card.toml`` reads that file, ``--policy my_pkg.my_module:make_policy`` loads a
researcher's own Python policy (the ``python`` adapter: the factory is called with the card's
params and must return an object following :class:`gdbench.policies.base.Policy`), and
``--policy-arg key=value`` overrides a parameter (values parsed as TOML: numbers, booleans,
strings, lists).
"""

from __future__ import annotations

import importlib
import inspect
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gdbench.errors import (
    EXTRAS,
    PolicySetupError,
    UnknownNameError,
    choices_text,
    did_you_mean,
    missing_extra_message,
)
from gdbench.paths import policies_dir

ADAPTERS: dict[str, str] = {
    "scripted": "gdbench.policies.expert:ScriptedExpert",
    "random": "gdbench.policies.baselines:RandomPolicy",
    "noop": "gdbench.policies.baselines:NoopPolicy",
    "replay": "gdbench.policies.baselines:ReplayPolicy",
    "remote": "gdbench.policies.remote:RemotePolicy",
    "metaworld_expert": "gdbench.policies.metaworld_expert:MetaWorldExpert",
    "gaussiandream_native": "gdbench.policies.native:NativeGaussianDream",
    "lerobot": "gdbench.policies.lerobot:LeRobotPolicy",
    "python": "",  # params["factory"] = "module:callable"
}
_FACTORY = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$")


class PolicyCardError(PolicySetupError):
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
    if _FACTORY.match(name_or_path):
        return PolicyCard(name_or_path.rpartition(":")[2], "python", {"factory": name_or_path},
                          f"Python policy {name_or_path}", "")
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
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as e:
        raise PolicyCardError(f"{path}: not UTF-8 text (byte {e.start}: {e.reason}); save it as UTF-8") from None
    except tomllib.TOMLDecodeError as e:
        raise PolicyCardError(f"{path}: not valid TOML: {e}") from None
    except OSError as e:
        raise PolicyCardError(f"{path}: cannot read it: {e.strerror or e}") from None
    pol = data.get("policy")
    if not isinstance(pol, dict):
        raise PolicyCardError(f"{path}: missing [policy] table with name and adapter")
    adapter = pol.get("adapter")
    if not isinstance(adapter, str):
        raise PolicyCardError(f"{path}: field 'policy.adapter': expected a string naming the adapter, got "
                              f"{adapter!r}; valid adapters: {choices_text(ADAPTERS)}")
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


def _import(target: str, card: PolicyCard) -> Any:
    module, _, attr = target.partition(":")
    try:
        return getattr(importlib.import_module(module), attr)
    except ImportError as e:
        top = (e.name or "").partition(".")[0]
        if top in EXTRAS and module.startswith("gdbench."):
            raise PolicyCardError(missing_extra_message(f"policy {card.name!r} ({card.adapter})", [top])) from None
        raise PolicyCardError(f"policy {card.name!r}: cannot import {module!r} ({e}); is it on PYTHONPATH?") from None
    except AttributeError:
        raise PolicyCardError(f"policy {card.name!r}: module {module!r} has no attribute {attr!r}") from None


def make_policy(card: PolicyCard, seed: int = 0) -> Any:
    """Instantiate the card's adapter with its params (imported only now)."""
    if card.adapter == "python":
        return _make_python_policy(card, seed)
    cls = _import(ADAPTERS[card.adapter], card)
    sig = inspect.signature(cls)
    unknown = [k for k in card.params if k not in sig.parameters]
    if unknown:
        valid = [k for k in sig.parameters if k != "seed"]
        raise PolicyCardError(
            f"policy {card.name!r} (adapter {card.adapter}): unknown parameter(s) {unknown}; valid: {choices_text(valid)}"
        )
    for key, value in card.params.items():
        check_param_type(card, key, value, sig.parameters[key].default)
    kwargs = dict(card.params)
    if "seed" in sig.parameters:
        kwargs.setdefault("seed", seed)
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as e:
        raise PolicyCardError(
            f"policy {card.name!r} (adapter {card.adapter}) rejected its parameters {card.params}: {e}"
        ) from None


def check_param_type(card: PolicyCard, key: str, value: Any, default: Any) -> None:
    """A parameter of the type its adapter's default has (an integer where the default is one, a finite
    number where it is a float, ...), else a :class:`PolicyCardError` naming it."""
    def bad(expected: str) -> PolicyCardError:
        return PolicyCardError(f"policy {card.name!r} (adapter {card.adapter}): parameter {key!r} must be {expected} "
                               f"(its default is {default!r}), got {value!r}")

    if default is inspect.Parameter.empty or default is None:
        return
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise bad("true or false")
    elif isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad("an integer")
    elif isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise bad("a finite number")
    elif isinstance(default, str):
        if not isinstance(value, str):
            raise bad("a string")
    elif isinstance(default, (list, tuple)) and not isinstance(value, (list, tuple)):
        raise bad("a list")


def _make_python_policy(card: PolicyCard, seed: int) -> Any:
    from gdbench.policies.base import Policy, Requirements

    params = dict(card.params)
    target = params.pop("factory", None)
    if not isinstance(target, str) or not _FACTORY.match(target):
        raise PolicyCardError(f"policy {card.name!r} (adapter python): params.factory must be 'module:callable', "
                              f"got {target!r}")
    factory = _import(target, card)
    if "seed" in inspect.signature(factory).parameters:
        params.setdefault("seed", seed)
    try:
        policy = factory(**params)
    except (TypeError, ValueError) as e:
        raise PolicyCardError(f"policy {card.name!r}: {target}({params}) failed: {e}") from None
    missing = [m for m in ("requirements", "reset", "act", "close") if not hasattr(policy, m)]
    if missing or not isinstance(policy, Policy) or not isinstance(policy.requirements, Requirements):
        raise PolicyCardError(
            f"policy {card.name!r}: {target} returned {type(policy).__name__}, which does not follow the Policy "
            f"protocol (needs a Requirements 'requirements' attribute and reset/act/close; missing: {missing or 'none'})"
        )
    return policy
