"""The results store of one evaluation run.

A run lives in ``<root>/runs/<run_id>/`` and holds two files:

``run.json``
    Written once, atomically (temp file + ``os.replace``) when the run is created::

        {"schema": 1, "run_id": ..., "created": "<ISO 8601 UTC>", "config": {...},
         "versions": {...}, "git_revision": "<sha>" | null, "machine": {...}}

``episodes.jsonl``
    One :meth:`EpisodeResult.to_json` object per line, appended, flushed and fsynced per episode,
    so a killed run loses at most the episode being written.

``actions/<suite>/<task>/<trial>.npz``
    The policy actions each episode executed (``actions``: float64, steps x action_dim), written
    before its line (``--save-actions``, the default); the ``replay`` policy reads them.

A run killed in the middle of a write can leave a partial last line. :meth:`RunStore.open` repairs it
(for ``--resume``): the unparsable tail is copied to ``episodes.jsonl.corrupt-<timestamp>`` and then
cut off. An episode that ended with an error may be run again (``--resume`` does): the new line
supersedes the error, which stays in the file. If an episode key has two results without an
error, :meth:`RunStore.load` keeps the first and warns.
"""

from __future__ import annotations

import io
import json
import os
import platform
import re
import secrets
import socket
import sys
import tempfile
import warnings
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from gdbench.errors import RunLockedError, StoreError
from gdbench.paths import EPISODES_FILE, RUN_FILE, episode_actions_path, git_revision
from gdbench.protocol.config import RunConfig
from gdbench.protocol.results import EpisodeResult

RUN_SCHEMA_VERSION = 1
LOCK_FILE = "run.lock"  # the writer's lock (see RunStore.lock)
DEFAULT_PACKAGES = ("gdbench", "numpy", "mujoco", "robosuite", "gymnasium", "scipy")

EpisodeKey = tuple[str, str, int]


class _Collect:
    """Sentinel type: "collect this value from the environment"."""


_COLLECT = _Collect()


# ----------------------------------------------------------------------------- metadata helpers


def new_run_id(prefix: str = "") -> str:
    """Return a sortable, unique run id such as ``20261214-124501-libero_spatial-scripted-ab12``.

    The timestamp is UTC; characters of ``prefix`` outside ``[A-Za-z0-9_.-]`` become ``_``.
    """
    stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    clean = re.sub(r"[^A-Za-z0-9_.-]+", "_", prefix).strip("_.-")
    suffix = secrets.token_hex(2)
    return f"{stamp}-{clean}-{suffix}" if clean else f"{stamp}-{suffix}"


def collect_versions(packages: list[str] | tuple[str, ...] = DEFAULT_PACKAGES) -> dict[str, str]:
    """Map each distribution name to its installed version, or ``"not installed"``."""
    out: dict[str, str] = {}
    for name in packages:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def machine_info() -> dict[str, Any]:
    """Describe the host: hostname, platform, cpu count and Python version."""
    return {
        "hostname": socket.gethostname(),
        "platform": platform.platform(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "python_implementation": platform.python_implementation(),
        "executable": sys.executable,
    }


def _utc_stamp() -> str:
    return datetime.now(UTC).strftime("%Y%m%dT%H%M%S%fZ")


def _fsync_dir(path: Path) -> None:
    """Make a rename/creation inside ``path`` durable (best effort; not supported everywhere)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` via a fsynced temp file in the same directory and ``os.replace``."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    _fsync_dir(path.parent)


# ----------------------------------------------------------------------------- episodes file


def _parse_line(line: bytes) -> EpisodeResult:
    """Decode one JSONL line; raise ValueError if it is not a valid episode record."""
    try:
        obj = json.loads(line)
        if not isinstance(obj, dict):
            raise TypeError("not a JSON object")
        return EpisodeResult.from_json(obj)
    except (ValueError, TypeError, KeyError) as exc:  # JSONDecodeError/UnicodeDecodeError are ValueErrors
        raise ValueError(str(exc)) from exc


@dataclass
class _Scan:
    results: list[EpisodeResult]
    tail: bytes  # bytes after the last newline that do not parse ("" if none)
    tail_offset: int  # file offset where ``tail`` starts
    needs_newline: bool  # last record parses but was written without its newline


def _scan(path: Path) -> _Scan:
    """Read every record of ``path``; only the unterminated last line may be unparsable."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return _Scan([], b"", 0, False)
    except OSError as exc:
        raise StoreError(f"cannot read {path}: {exc.strerror or exc}") from exc
    results: list[EpisodeResult] = []
    lines = data.split(b"\n")
    last = lines.pop()  # b"" when the file ends with a newline
    offset = 0
    for lineno, line in enumerate(lines, start=1):
        if line.strip():
            try:
                results.append(_parse_line(line))
            except ValueError as exc:
                raise StoreError(
                    f"{path}: line {lineno} is not a valid episode record ({exc}); only a partial last line is "
                    f"repaired automatically: `gdbench repair {path.parent}` keeps every valid episode (the damaged "
                    f"lines are set aside), then `gdbench run --resume {path.parent}` re-runs the rest"
                ) from exc
        offset += len(line) + 1
    if not last.strip():  # complete file (a blank unterminated tail is harmless JSONL whitespace)
        return _Scan(results, b"", offset, False)
    try:
        results.append(_parse_line(last))
    except ValueError:
        return _Scan(results, last, offset, False)
    return _Scan(results, b"", offset + len(last), True)


# ----------------------------------------------------------------------------- the store


def _make_run_dir(run_dir: Path, run_json: str) -> None:
    """Create a new run's folder with its ``run.json`` and an empty, fsynced ``episodes.jsonl``; a folder that
    exists is refused, and one half made (a full disk, no permission) is removed again."""
    try:
        run_dir.parent.mkdir(parents=True, exist_ok=True)
        run_dir.mkdir()
    except FileExistsError as exc:
        raise StoreError(f"cannot create run directory {run_dir}: it already exists "
                         "(use a new run id, or resume it)") from exc
    except OSError as exc:
        raise StoreError(f"cannot create run directory {run_dir}: {exc.strerror or exc}") from exc
    try:
        atomic_write_text(run_dir / RUN_FILE, run_json)
        with open(run_dir / EPISODES_FILE, "xb") as f:
            os.fsync(f.fileno())
    except OSError as exc:
        for name in (RUN_FILE, EPISODES_FILE):
            try:
                (run_dir / name).unlink()
            except OSError:
                pass
        try:
            run_dir.rmdir()
        except OSError:
            pass
        raise StoreError(f"cannot write to run directory {run_dir}: {exc.strerror or exc}") from exc


class RunStore:
    """One run directory: its ``run.json`` metadata and its append-only ``episodes.jsonl``."""

    def __init__(self, run_dir: Path, meta: dict[str, Any]) -> None:
        """Wrap an existing run directory; use :meth:`create` or :meth:`open` instead."""
        self.run_dir = run_dir
        self.meta = meta
        self._keys: set[EpisodeKey] | None = None  # keys with a result that is not an error
        self._errors: set[EpisodeKey] = set()  # keys whose only results are errors (may be re-run)
        self._lock_fd: int | None = None  # the writer's lock on run.lock (see lock)

    # --- construction

    @classmethod
    def create(
        cls,
        root: str | os.PathLike[str],
        run_id: str,
        config: dict[str, Any],
        *,
        versions: dict[str, Any] | None = None,
        git_rev: str | None | _Collect = _COLLECT,
        machine: dict[str, Any] | None = None,
        lock: bool = False,
    ) -> RunStore:
        """Create ``<root>/runs/<run_id>/`` with its ``run.json`` and an empty ``episodes.jsonl``.

        ``versions``, ``git_rev`` and ``machine`` are collected from the environment when not given
        (``git_rev`` from the checkout holding the gdbench package). Raises :class:`StoreError` if
        the run directory already exists, cannot be created or is not writable, or if ``config`` is
        not JSON-serializable.
        """
        if not run_id or "/" in run_id or os.sep in run_id or run_id in (".", ".."):
            raise StoreError(f"invalid run id {run_id!r}")
        run_dir = Path(root) / "runs" / run_id
        meta: dict[str, Any] = {
            "schema": RUN_SCHEMA_VERSION,
            "run_id": run_id,
            "created": datetime.now(UTC).isoformat(timespec="microseconds"),
            "config": config,
            "versions": collect_versions() if versions is None else versions,
            "git_revision": git_revision(Path(__file__).parent) if isinstance(git_rev, _Collect)
            else git_rev,
            "machine": machine_info() if machine is None else machine,
        }
        try:
            text = json.dumps(meta, indent=2, allow_nan=False) + "\n"
        except (TypeError, ValueError) as exc:
            raise StoreError(f"run config for {run_dir} is not JSON-serializable: {exc}") from exc

        _make_run_dir(run_dir, text)
        _fsync_dir(run_dir.parent)
        store = cls(run_dir, meta)
        store._keys = set()
        if lock:
            store.lock()
        return store

    @classmethod
    def open(cls, run_dir: str | os.PathLike[str], *, repair: bool = True, lock: bool = False) -> RunStore:
        """Open an existing run directory, e.g. for ``--resume``.

        With ``repair`` (the default) an unparsable partial last line of ``episodes.jsonl`` is
        copied to ``episodes.jsonl.corrupt-<timestamp>`` and cut off, and a missing final newline is
        added, so that appending can continue. With ``repair=False`` nothing is modified (for
        read-only use such as reports); :meth:`load` then skips such a line with a warning. With
        ``lock`` the writer's lock is taken first (:meth:`lock`), so a repair never cuts a line
        another writer is appending.
        """
        path = Path(run_dir)
        run_file = path / RUN_FILE
        if not run_file.is_file():
            raise StoreError(f"not a run directory: {path} (no {RUN_FILE})")
        try:
            meta = json.loads(run_file.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise StoreError(f"cannot read {run_file}: {exc}") from exc
        if not isinstance(meta, dict) or not isinstance(meta.get("config"), dict):
            raise StoreError(f"{run_file} is not a run description (no 'config' object)")
        store = cls(path, meta)
        if lock:
            store.lock()
        if repair:
            store._repair()
        return store

    # --- the writer's lock

    def lock(self) -> None:
        """Take the run's writer lock (``run.lock``, an advisory ``flock``): one process appends to a
        run at a time. The operating system drops the lock when its holder exits, however it exits,
        so a lock left by a dead process is never in the way. Raises :class:`RunLockedError` naming
        the holder when another process has it."""
        import fcntl

        if self._lock_fd is not None:
            return
        path = self.run_dir / LOCK_FILE
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise StoreError(f"cannot lock {self.run_dir}: {exc.strerror or exc}") from exc
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 300, 0).decode("utf-8", errors="replace").strip() or "another process"
            os.close(fd)
            raise RunLockedError(f"run {self.run_dir} is being written by {holder}; wait for it to end (or stop "
                                 f"it), then resume") from None
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"gdbench pid {os.getpid()} on {socket.gethostname()} since {_utc_stamp()}\n".encode(), 0)
        except OSError:
            pass  # the lock holds without its note
        self._lock_fd = fd

    def release(self) -> None:
        """Drop the writer's lock (also dropped when the process exits)."""
        fd, self._lock_fd = self._lock_fd, None
        if fd is not None:
            os.close(fd)

    def __del__(self) -> None:
        try:
            self.release()
        except Exception:  # noqa: BLE001, S110 - interpreter shutdown
            pass

    # --- metadata

    @property
    def run_id(self) -> str:
        """The run id (the directory name if ``run.json`` lacks it)."""
        return str(self.meta.get("run_id") or self.run_dir.name)

    @property
    def config(self) -> dict[str, Any]:
        """The caller's run configuration as stored in ``run.json``."""
        config: dict[str, Any] = self.meta["config"]
        return config

    @property
    def run_config(self) -> RunConfig:
        """The run's typed configuration (:class:`gdbench.protocol.config.RunConfig`)."""
        return RunConfig.from_json(self.config, str(self.run_dir / RUN_FILE))

    @property
    def created(self) -> str | None:
        """ISO 8601 UTC creation time from ``run.json``, if recorded."""
        value = self.meta.get("created")
        return value if isinstance(value, str) else None

    @property
    def episodes_path(self) -> Path:
        """Path of ``episodes.jsonl``."""
        return self.run_dir / EPISODES_FILE

    # --- episodes

    def _repair(self) -> None:
        """Cut off (and keep a copy of) an unparsable partial last line; add a missing newline."""
        path = self.episodes_path
        scan = _scan(path)
        try:
            if scan.tail:
                corrupt = path.with_name(f"{EPISODES_FILE}.corrupt-{_utc_stamp()}")
                try:
                    with open(corrupt, "xb") as f:
                        f.write(scan.tail)
                        f.flush()
                        os.fsync(f.fileno())
                except OSError:
                    corrupt.unlink(missing_ok=True)  # no empty copy left behind (a full disk)
                    raise
                with open(path, "r+b") as f:
                    f.truncate(scan.tail_offset)
                    f.flush()
                    os.fsync(f.fileno())
                warnings.warn(
                    f"{path}: dropped a partial last line ({len(scan.tail)} bytes, kept in {corrupt})",
                    RuntimeWarning, stacklevel=3,
                )
            elif scan.needs_newline:
                with open(path, "ab") as f:
                    f.write(b"\n")
                    f.flush()
                    os.fsync(f.fileno())
            elif not path.exists():
                path.touch()
        except OSError as exc:
            raise StoreError(f"cannot repair {path}: {exc.strerror or exc}") from exc

    def repair_damage(self) -> tuple[int, list[int], Path | None]:
        """Set aside every line of ``episodes.jsonl`` that is not a valid episode record, wherever it is
        (a disk or a copy that damaged the middle of the file, not only a torn last line), keeping every
        valid one in order: the damaged lines go to ``episodes.jsonl.corrupt-<timestamp>`` (each with its
        line number), then the valid lines replace the file atomically (a crash leaves the old or the new
        file, never a mix). Take the writer's lock first (``open(..., lock=True)``).

        Returns (episodes kept, the damaged line numbers, the file they were set aside in or None).
        A later ``--resume`` re-runs the trials whose lines were damaged."""
        path = self.episodes_path
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            return 0, [], None
        except OSError as exc:
            raise StoreError(f"cannot read {path}: {exc.strerror or exc}") from exc
        kept: list[bytes] = []
        bad: list[tuple[int, bytes]] = []
        for lineno, line in enumerate(data.split(b"\n"), start=1):
            if not line.strip():
                continue
            try:
                _parse_line(line)
            except ValueError:
                bad.append((lineno, line))
                continue
            kept.append(line)
        if not bad:
            if data and not data.endswith(b"\n"):
                self._repair()  # a missing final newline only
            return len(kept), [], None
        aside = path.with_name(f"{EPISODES_FILE}.corrupt-{_utc_stamp()}")
        tmp = path.with_name(f".{EPISODES_FILE}.{os.getpid()}.repair")
        try:
            with open(aside, "xb") as f:
                for lineno, line in bad:
                    f.write(b"line %d: " % lineno + line + b"\n")
                f.flush()
                os.fsync(f.fileno())
            with open(tmp, "wb") as f:
                f.write(b"".join(line + b"\n" for line in kept))
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
            _fsync_dir(path.parent)
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            raise StoreError(f"cannot repair {path}: {exc.strerror or exc} (the file is unchanged)") from exc
        self._keys = None  # read again on the next load
        return len(kept), [n for n, _ in bad], aside

    def load(self) -> list[EpisodeResult]:
        """Return the run's episodes, each key once: its first result without an error, else its
        last error (a re-run supersedes an error).

        Warns (``RuntimeWarning``) about duplicate keys and about a partial last line (only seen when
        the store was opened with ``repair=False`` or another process is writing).
        """
        scan = _scan(self.episodes_path)
        if scan.tail:
            warnings.warn(f"{self.episodes_path}: ignoring a partial last line ({len(scan.tail)} bytes)",
                          RuntimeWarning, stacklevel=2)
        final: dict[EpisodeKey, EpisodeResult] = {}  # first non-error result, else the last error
        dupes: list[EpisodeKey] = []
        for result in scan.results:
            prev = final.get(result.key)
            if prev is not None and prev.error is None:
                if result.error is None:
                    dupes.append(result.key)
                continue
            final[result.key] = result
        if dupes:
            shown = ", ".join(map(str, dupes[:5])) + (" ..." if len(dupes) > 5 else "")
            warnings.warn(f"{self.episodes_path}: {len(dupes)} duplicate episode key(s), kept the first "
                          f"occurrence of each: {shown}", RuntimeWarning, stacklevel=2)
        out = list(final.values())
        seen = {k for k, r in final.items() if r.error is None}
        self._errors = {k for k, r in final.items() if r.error is not None}
        self._keys = seen
        return out

    def done_keys(self, *, include_errors: bool = False) -> set[EpisodeKey]:
        """The (suite, task, trial) keys already recorded without an error (to skip on resume);
        with ``include_errors`` also those whose only results are errors."""
        if self._keys is None:
            self.load()
        assert self._keys is not None
        return set(self._keys) | (self._errors if include_errors else set())

    def save_actions(self, result: EpisodeResult) -> None:
        """Write the episode's executed actions (before its line is appended)."""
        if result.actions is None:
            return
        path = episode_actions_path(self.run_dir, *result.key)
        buf = io.BytesIO()  # compressed in memory: a full disk fails a plain write, never inside the zip writer
        np.savez_compressed(buf, actions=np.asarray(result.actions, dtype=np.float64))
        tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.npz")  # unique per writer
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            with open(tmp, "wb") as f:
                f.write(buf.getvalue())
            os.replace(tmp, path)
        except OSError as exc:
            try:
                tmp.unlink()
            except OSError:
                pass
            raise StoreError(f"cannot write {path}: {exc.strerror or exc}") from exc

    def append(self, result: EpisodeResult) -> None:
        """Append one episode as a JSON line, flushed and fsynced before returning.

        Raises :class:`StoreError` if the key is already recorded (an error may be superseded) or
        the file cannot be written.
        """
        if self._keys is None:
            self.load()
        keys = self._keys
        assert keys is not None
        if result.key in keys:
            raise StoreError(f"{self.episodes_path}: episode {result.key} is already recorded")
        line = (json.dumps(result.to_json(), separators=(",", ":")) + "\n").encode("utf-8")
        try:
            fd = os.open(self.episodes_path, os.O_WRONLY | os.O_APPEND)
            try:
                end = os.lseek(fd, 0, os.SEEK_END)
                try:
                    view = memoryview(line)
                    while view:  # unbuffered: a short write continues, a failed one raises here
                        view = view[os.write(fd, view):]
                    os.fsync(fd)
                except OSError:
                    os.ftruncate(fd, end)  # a full disk: no partial line left behind (the episode runs again)
                    raise
            finally:
                os.close(fd)
        except OSError as exc:
            raise StoreError(f"cannot append to {self.episodes_path}: {exc.strerror or exc}") from exc
        if result.error is None:
            keys.add(result.key)
            self._errors.discard(result.key)
        else:
            self._errors.add(result.key)

    def __repr__(self) -> str:
        """Short description with the run directory."""
        return f"RunStore({str(self.run_dir)!r})"
