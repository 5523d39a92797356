"""``gdbench merge``: shard runs (``gdbench run --shard I/N``, e.g. one per job of a cluster's job
array) joined into one run.

The shards must be slices of one configuration: the same suite, tasks, trials, policy card and
parameters, seeds, budgets and observation convention, and the same source files (by content
hash: the paths may differ between machines). Only how each ran may differ (its slice, worker
count, recordings). Each (task, trial) is kept once: its first result without an error, else its
last error. The merged run is an ordinary run of the whole plan: tables read it like any other,
and ``gdbench run --resume`` runs what no shard finished.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gdbench.errors import StoreError
from gdbench.paths import episode_actions_path
from gdbench.protocol.results import EpisodeResult
from gdbench.protocol.sources import SOURCES_DIR
from gdbench.protocol.store import RunStore, new_run_id

HOW_IT_RAN = ("shard", "workers", "recording", "save_actions")  # may differ between the shards of one run


@dataclass
class Merged:
    store: RunStore
    shards: list[tuple[int, int] | None]
    episodes: int
    duplicates: int  # results of a key already kept (a shard given twice, overlapping reruns)
    missing: list[tuple[str, int]] = field(default_factory=list)  # (task, trial) no shard finished


def _what_ran(config: dict[str, Any]) -> dict[str, Any]:
    """A run's configuration without how it ran, its sources by content only."""
    out = {k: v for k, v in config.items() if k not in HOW_IT_RAN and k != "merged_from"}
    out["sources"] = {k: v.get("sha256") for k, v in (config.get("sources") or {}).items()}
    return out


def _differences(a: dict[str, Any], b: dict[str, Any]) -> list[str]:
    keys = sorted(set(a) | set(b))
    return [f"{k}: {a.get(k)!r} vs {b.get(k)!r}" for k in keys if a.get(k) != b.get(k)]


def merge_runs(run_dirs: list[Path], root: Path, run_id: str | None = None) -> Merged:
    """Merge the runs ``run_dirs`` into a new run under ``root/runs/``; refuses runs that are not
    shards of one configuration (:class:`StoreError` naming the fields)."""
    if not run_dirs:
        raise StoreError("nothing to merge: give the shard runs' folders")
    stores = [RunStore.open(d, repair=False) for d in run_dirs]
    first = _what_ran(stores[0].config)
    for s in stores[1:]:
        diffs = _differences(first, _what_ran(s.config))
        if diffs:
            raise StoreError(f"{s.run_dir} and {stores[0].run_dir} are not shards of one run; they differ in "
                             + "; ".join(diffs[:5]) + (" ..." if len(diffs) > 5 else ""))
    config = stores[0].run_config
    keep: dict[tuple[str, str, int], tuple[EpisodeResult, RunStore]] = {}
    duplicates = 0
    planned = {(config.suite, t, i) for t, i in config.plan()}
    for s in stores:
        for r in s.load():
            if r.key not in planned:
                raise StoreError(f"{s.run_dir}: episode {r.key} is not in the plan of its run")
            prev = keep.get(r.key)
            if prev is None or (prev[0].error is not None and r.error is None):
                duplicates += prev is not None
                keep[r.key] = (r, s)
            else:
                duplicates += 1
    raw = dict(stores[0].config)
    raw.update(shard=None, workers=max(int(s.config.get("workers", 1)) for s in stores),
               save_actions=all(s.config.get("save_actions", True) for s in stores),
               merged_from=[{"run": str(s.run_dir), "run_id": s.run_id, "shard": s.config.get("shard"),
                             "git_revision": s.meta.get("git_revision"),
                             "host": (s.meta.get("machine") or {}).get("hostname")} for s in stores])
    rid = run_id or new_run_id(f"{config.suite}-{config.policy}-merged")
    out = RunStore.create(root, rid, raw, versions=stores[0].meta.get("versions") or {},
                          git_rev=stores[0].meta.get("git_revision"), machine=stores[0].meta.get("machine") or {},
                          lock=True)
    try:
        kept_sources = stores[0].run_dir / SOURCES_DIR
        if kept_sources.is_dir():
            shutil.copytree(kept_sources, out.run_dir / SOURCES_DIR)
        for t, i in config.plan():
            entry = keep.get((config.suite, t, i))
            if entry is None:
                continue
            result, src = entry
            actions = episode_actions_path(src.run_dir, *result.key)
            if actions.is_file():
                dst = episode_actions_path(out.run_dir, *result.key)
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(actions, dst)
            out.append(result)
    finally:
        out.release()
    missing = [(t, i) for t, i in config.plan() if (config.suite, t, i) not in keep
               or keep[(config.suite, t, i)][0].error is not None]
    return Merged(out, [s.run_config.shard for s in stores], len(keep), duplicates, missing)
