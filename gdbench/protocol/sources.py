"""The files a run is configured from, pinned: what ran is what was recorded.

A run records the suite file, the suite's init-state manifest and the policy card it was started
from (path and sha256 of the content) in ``run.json`` (``config.sources``) and keeps copies of
the suite file and the card in ``<run>/sources/``. Its workers receive the validated task specs
themselves, never a name to look up again. A resume recomputes the hashes and refuses a file that
changed, naming the fields that differ from the kept copy.
"""

from __future__ import annotations

import hashlib
import shutil
import tomllib
from pathlib import Path
from typing import Any

SOURCES_DIR = "sources"
KEPT = {"suite": "suite.toml", "policy_card": "policy_card.toml"}  # copies kept in <run>/sources/


def file_source(path: str | Path) -> dict[str, str]:
    """A file's resolved path and the sha256 of its bytes."""
    p = Path(path).resolve()
    return {"path": str(p), "sha256": hashlib.sha256(p.read_bytes()).hexdigest()}


def run_sources(suite_file: Path, manifest: Path, card_file: str | None) -> dict[str, dict[str, str]]:
    """The sources of a run: its suite file, the init-state manifest (when the suite has one) and its
    policy card (when it is a file; a ``module:factory`` policy has none)."""
    out = {"suite": file_source(suite_file)}
    if manifest.is_file():
        out["init_states"] = file_source(manifest)
    if card_file and Path(card_file).is_file():
        out["policy_card"] = file_source(card_file)
    return out


def keep_sources(run_dir: Path, sources: dict[str, dict[str, str]]) -> None:
    """Copy the suite file and the policy card into ``<run>/sources/``."""
    d = Path(run_dir) / SOURCES_DIR
    d.mkdir(exist_ok=True)
    for key, name in KEPT.items():
        if key in sources:
            shutil.copyfile(sources[key]["path"], d / name)


def _flat(value: Any, prefix: str = "") -> dict[str, Any]:
    """A TOML document as dotted keys (tasks by their name where they have one)."""
    if isinstance(value, dict):
        out: dict[str, Any] = {}
        for k, v in value.items():
            out.update(_flat(v, f"{prefix}.{k}" if prefix else str(k)))
        return out
    if isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
        out = {}
        for i, v in enumerate(value):
            out.update(_flat(v, f"{prefix}[{v.get('name', i)}]"))
        return out
    return {prefix: value}


def toml_differences(old_text: str, new_text: str, limit: int = 6) -> list[str]:
    """The fields that differ between two TOML documents, as ``key: old -> new``."""
    try:
        old, new = _flat(tomllib.loads(old_text)), _flat(tomllib.loads(new_text))
    except tomllib.TOMLDecodeError:
        return ["the file is no longer valid TOML"]
    keys = sorted(set(old) | set(new))
    out = [f"{k}: {old.get(k, '(absent)')!r} -> {new.get(k, '(absent)')!r}" for k in keys if old.get(k) != new.get(k)]
    if len(out) > limit:
        out = [*out[:limit], f"... and {len(out) - limit} more"]
    return out or ["formatting or comments only"]


def changed_sources(run_dir: Path, recorded: dict[str, dict[str, str]],
                    current: dict[str, dict[str, str]]) -> list[str]:
    """What differs between a run's recorded sources and the files as they are now (empty: nothing)."""
    out = []
    for key, rec in recorded.items():
        now = current.get(key)
        if now is None:
            out.append(f"{key} {rec['path']}: no longer found")
            continue
        if now["sha256"] == rec["sha256"]:
            continue
        what = f"{key} {now['path']} changed since the run started"
        kept = Path(run_dir) / SOURCES_DIR / KEPT.get(key, "")
        if key in KEPT and kept.is_file():
            diffs = toml_differences(kept.read_text(encoding="utf-8"), Path(now["path"]).read_text(encoding="utf-8"))
            what += " (" + "; ".join(diffs) + ")"
        out.append(what)
    return out
