"""What a policy server says it serves, to tell whether the policy behind an address changed.

Below every layer (the remote client, the runner and the reports read it): a resumed or long run of a
served policy continues only while the server says it serves the policy its episodes ran.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

# the fields of a foreign (openpi-protocol) server's metadata that say which weights it serves, when it has them
FOREIGN_IDENTITY_KEYS = ("identity", "checkpoint", "checkpoint_hash", "weights_sha256", "model")


def served_fingerprint(metadata: Mapping[str, Any]) -> dict[str, str]:
    """What a policy server's metadata says of the policy it serves that a new checkpoint changes: a gdbench
    server's policy, identity and weights' sha256 (``gdbench serve``), a foreign server's
    :data:`FOREIGN_IDENTITY_KEYS` fields. ``{}``: the server gives no identity, so whether it still serves
    the same policy cannot be checked (unverifiable)."""
    served = metadata.get("gdbench") if isinstance(metadata, Mapping) else None
    if isinstance(served, Mapping):
        fields = {k: served.get(k) for k in ("policy", "identity", "weights_sha256")}
    else:
        fields = {k: metadata.get(k) for k in FOREIGN_IDENTITY_KEYS} if isinstance(metadata, Mapping) else {}
    return {k: v if isinstance(v, str) else json.dumps(v, sort_keys=True, default=str)
            for k, v in fields.items() if v not in (None, "", {}, [])}


def fingerprint_text(fingerprint: Mapping[str, str]) -> str:
    """A fingerprint as error messages show it."""
    return ", ".join(f"{k} {v[:24]}" for k, v in fingerprint.items()) or "no identity"
