"""Frozen initial states: 50 per task, drawn from seeds of (suite, task, trial), committed to git.

Trial ``i`` of ``suite/task`` starts from the scene sampled (collision-free) with the seed
:func:`gdbench.seeding.trial_seed` ``(suite, task, i)``, stored as MuJoCo's full integration
state. Files: ``suites/init_states/<suite>/<task>.npz`` (``states``, ``seeds``) and a manifest
``suites/init_states/<suite>.json`` with each state's content hash. ``gdbench plan --verify``
regenerates every state and reports any difference; loading checks the hashes.
"""

from __future__ import annotations

import json
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gdbench.errors import GdbenchError, InitStateError
from gdbench.families.registry import family_of, get_family
from gdbench.paths import suites_dir
from gdbench.sim.scene import state_hash
from gdbench.suites.spec import SuiteSpec, TaskSpec


def states_dir(suite: str, root: Path | None = None) -> Path:
    return (root or suites_dir()) / "init_states" / suite


def manifest_path(suite: str, root: Path | None = None) -> Path:
    return (root or suites_dir()) / "init_states" / f"{suite}.json"


def generate_task_states(task: TaskSpec) -> tuple[np.ndarray, np.ndarray]:
    """Sample the ``task.trials`` frozen states of a task and their seeds (its family says how:
    a scene's integration state, a Meta-World configuration vector)."""
    return family_of(task).sample_states(task)


def write_suite_states(suite: SuiteSpec, root: Path | None = None, progress=None) -> Path:
    """Generate and write the frozen states of every task of ``suite``; returns the manifest path."""
    d = states_dir(suite.name, root)
    d.mkdir(parents=True, exist_ok=True)
    manifest: dict = {"suite": suite.name, "version": suite.version, "tasks": {}}
    stored = get_family(suite.family).stores_states
    for task in suite.tasks:
        states, seeds = generate_task_states(task)
        if stored:
            np.savez_compressed(d / f"{task.name}.npz", states=states, seeds=seeds)
        manifest["tasks"][task.name] = {
            "trials": len(states),
            "state_size": int(states.shape[1]),
            "hashes": [state_hash(s) for s in states],
        }
        if progress is not None:
            progress(task.name)
    path = manifest_path(suite.name, root)
    path.write_text(json.dumps(manifest, indent=1) + "\n")
    return path


@dataclass(frozen=True)
class Difference:
    task: str
    trial: int | None
    message: str


def verify_suite_states(suite: SuiteSpec, root: Path | None = None, progress=None) -> list[Difference]:
    """Regenerate every frozen state and compare with the committed files; [] when identical."""
    diffs: list[Difference] = []
    external = not get_family(suite.family).stores_states
    for task in suite.tasks:
        try:
            stored = load_task_states(task, root)
            fresh, _ = generate_task_states(task)
        except GdbenchError as e:
            diffs.append(Difference(task.name, None, str(e)))
            continue
        if external:  # the benchmark ships the states; the manifest has their hashes
            hashes = [state_hash(s) for s in fresh]
            if len(hashes) != len(stored):
                diffs.append(Difference(task.name, None, f"{len(stored)} hashes stored, {len(hashes)} states shipped"))
            diffs.extend(Difference(task.name, i, f"state {h} shipped, {s} recorded")
                         for i, (h, s) in enumerate(zip(hashes, stored)) if h != s)
        elif fresh.shape != stored.shape:
            diffs.append(Difference(task.name, None, f"shape {stored.shape} stored, {fresh.shape} regenerated"))
        else:
            for i in range(len(fresh)):
                if state_hash(fresh[i]) != state_hash(stored[i]):
                    err = float(np.max(np.abs(fresh[i] - stored[i])))
                    diffs.append(Difference(task.name, i, f"state differs (max abs difference {err:.3g})"))
        if progress is not None:
            progress(task.name)
    return diffs


def load_task_states(task: TaskSpec, root: Path | None = None) -> np.ndarray:
    """The frozen states of ``task`` (checked against the manifest's hashes); for a family whose
    states an external benchmark ships (``Family.stores_states`` False), the manifest's hashes of
    them (strings), which the task's env checks when it restores a trial."""
    if not get_family(task.family).stores_states:
        return load_task_hashes(task, root)
    path = states_dir(task.suite, root) / f"{task.name}.npz"
    mpath = manifest_path(task.suite, root)
    hint = f"generate them with `gdbench plan --suite {task.suite} --write`"
    if not path.is_file() or not mpath.is_file():
        raise InitStateError(f"no frozen init states for {task.suite}/{task.name} at {path}; {hint}")
    try:
        with np.load(path) as f:
            states = np.array(f["states"], dtype=np.float64)
        manifest = json.loads(mpath.read_text())
        hashes = manifest["tasks"][task.name]["hashes"]
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as e:  # a damaged file
        raise InitStateError(f"cannot read frozen init states {path} ({type(e).__name__}: {e}): the file is "
                             f"damaged or not gdbench's; {hint}") from None
    if len(hashes) != len(states):
        raise InitStateError(f"{path}: {len(states)} states but the manifest lists {len(hashes)}; {hint}")
    for i, (s, h) in enumerate(zip(states, hashes)):
        if state_hash(s) != h:
            raise InitStateError(f"{path}: trial {i} does not match its hash in {mpath} (file corrupt?); {hint}")
    return states


def load_task_hashes(task: TaskSpec, root: Path | None = None) -> np.ndarray:
    """The manifest's hashes of ``task``'s init states (a family whose benchmark ships the states)."""
    mpath = manifest_path(task.suite, root)
    hint = f"write it with `gdbench plan --suite {task.suite} --write`"
    try:
        hashes = json.loads(mpath.read_text())["tasks"][task.name]["hashes"]
    except (OSError, KeyError, ValueError) as e:
        raise InitStateError(f"no init-state manifest for {task.suite}/{task.name} in {mpath} ({e}); {hint}") from None
    if len(hashes) < task.trials:
        raise InitStateError(f"{mpath}: {task.name} has {len(hashes)} init states, the suite asks for {task.trials}")
    return np.array(hashes, dtype=str)
