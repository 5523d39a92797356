"""A soak under random faults: runs of a mix of suites, SIGKILLed at random seeded moments and resumed, must end
equal to uninterrupted runs of the same trials.

For ``--minutes`` (default 120) it runs, round after round, one ``gdbench run`` of each configuration below
(procedural LIBERO-style in-process, the same against a served policy, Meta-World in-process, official
LIBERO-Object in its own interpreter), each in a fresh results folder. While a run is going, at a moment drawn
from the soak's seeded generator (once the run has stored one or two more episodes since the previous fault,
within one episode's length after that: the same pace on an idle and on a loaded machine, and every run
finishes), it SIGKILLs one of: the driver, one of its workers, the official benchmark's interpreter (official
runs) or the policy server (served runs), restarts what it killed (a server on its port, a driver with
``--resume``) and goes on until the run is complete with no episode ending in an error. Every
finished run is then compared with the uninterrupted reference run of its configuration (made first, once):
the same episodes (task, trial), each once, with the same success, steps and final simulator state hash.

Not part of ``make test`` (it runs for hours). It prints the faults by kind and ends with the line
``soak: F faults, R resumes, E episodes, M mismatches``; it exits 1 when M is not 0.

    .venv/bin/python bench/soak.py --minutes 120 --workers 2 [--out /tmp/soak --seed 0]
"""

from __future__ import annotations

import argparse
import json
import os
import random
import select
import shutil
import signal
import subprocess
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "gdbench.cli"]


@dataclass(frozen=True)
class Config:
    name: str
    args: tuple[str, ...]  # gdbench run's suite, tasks and trials
    served: bool = False  # against `gdbench serve --policy scripted`
    official: bool = False  # the official benchmark's interpreter is a process to kill


CONFIGS = (
    Config("procedural", ("--suite", "libero_spatial", "--task", "on_stove", "--task", "table_center",
                          "--trials", "6")),
    Config("served", ("--suite", "libero_object", "--task", "butter", "--trials", "6"), served=True),
    Config("metaworld", ("--suite", "metaworld_mt10", "--task", "reach", "--task", "drawer_close", "--trials", "6",
                         "--policy", "metaworld-expert")),
    Config("official", ("--suite", "official_libero_object", "--task",
                        "pick_up_the_alphabet_soup_and_place_it_in_the_basket", "--trials", "4"), official=True),
)


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("GDBENCH_")}
    env.setdefault("MUJOCO_GL", "osmesa")
    env.setdefault("PYOPENGL_PLATFORM", "osmesa")
    return env


def children(pid: int) -> list[int]:
    """Every descendant of ``pid`` (from /proc), nearest first."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop(0)
        try:
            kids = [int(c) for c in Path(f"/proc/{p}/task/{p}/children").read_text().split()]
        except OSError:
            kids = []
        out += kids
        todo += kids
    return out


def cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


class Server:
    """`gdbench serve --policy scripted` on a fixed port (a restart comes back on the same address)."""

    def __init__(self) -> None:
        self.proc: subprocess.Popen[str] | None = None
        self.port = 0

    def start(self) -> None:
        for _ in range(50):  # the port may be held a moment after a kill
            proc = subprocess.Popen([*CLI, "serve", "--policy", "scripted", "--port", str(self.port)],
                                    stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=_env(),
                                    cwd=REPO)
            assert proc.stdout is not None
            ready, _, _ = select.select([proc.stdout], [], [], 120)
            line = proc.stdout.readline() if ready else ""
            if "ws://127.0.0.1:" in line:
                self.proc, self.port = proc, int(line.split("ws://127.0.0.1:")[1].split()[0])
                return
            proc.kill()
            proc.wait()
            time.sleep(0.2)
        raise SystemExit(f"cannot start a policy server on port {self.port}")

    def kill(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
            self.proc = None

    def stop(self) -> None:
        if self.proc is not None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
            self.proc = None


def run_args(cfg: Config, out: Path, workers: int, server: Server) -> list[str]:
    policy = ("--policy", "remote", "--policy-arg", f"port={server.port}") if cfg.served else ()
    return [*CLI, "run", *cfg.args, *policy, "--workers", str(workers), "--out", str(out)]


def episodes(out: Path) -> tuple[dict[tuple[str, int], tuple], int]:
    """The run's final episodes (key -> success, steps, final hash) and how many keys were recorded twice
    without an error (a duplicate: never allowed)."""
    (run_dir,) = [p for p in (out / "runs").iterdir() if p.is_dir()]
    final: dict[tuple[str, int], tuple] = {}
    dupes = 0
    for line in (run_dir / "episodes.jsonl").read_text().splitlines():
        if not line.strip():
            continue
        e = json.loads(line)
        key = (e["task"], e["trial"])
        if e["error"] is not None:
            final.setdefault(key, ("error",))
            continue
        if key in final and final[key] != ("error",):
            dupes += 1
            continue
        final[key] = (e["success"], e["steps"], e["final_state_hash"])
    return final, dupes


def run_dir_of(out: Path) -> Path | None:
    dirs = [p for p in (out / "runs").iterdir() if p.is_dir()] if (out / "runs").is_dir() else []
    return dirs[0] if dirs else None


def faulted_run(cfg: Config, out: Path, workers: int, server: Server, rng: random.Random, faults: Counter,
                deadline: float, episode_s: float) -> int:
    """One run of ``cfg`` under faults until it is complete; the number of resumes it took. A fault strikes
    once the run has stored one or two more episodes (without an error) since the previous fault, at a seeded
    moment within one episode's length after that (``episode_s``: the reference run's time per episode and
    worker): faults come at the same pace on an idle and a loaded machine, and every run still finishes."""
    resumes = 0
    stored = 0  # episodes stored without an error when the last fault struck
    proc = subprocess.Popen(run_args(cfg, out, workers, server), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, env=_env(), cwd=REPO)
    while True:
        more, delay = rng.randint(1, 2), rng.uniform(0.0, 1.0) * episode_s  # the seeded moment of the next fault
        while proc.poll() is None and time.monotonic() < deadline and valid_episodes(out) < stored + more:
            time.sleep(0.1)
        t0 = time.monotonic()
        while proc.poll() is None and time.monotonic() - t0 < delay:
            time.sleep(0.05)
        if proc.poll() is None and time.monotonic() < deadline:
            stored = valid_episodes(out)
            kinds = ["driver"]
            kids = [p for p in children(proc.pid) if "python" in cmdline(p)
                    and not any(x in cmdline(p) for x in ("resource_tracker", "forkserver"))]
            workers_ = [p for p in kids if "official/worker" not in cmdline(p) and "venv-libero" not in cmdline(p)]
            official = [p for p in kids if "venv-libero" in cmdline(p) or "official/worker" in cmdline(p)]
            if workers_:
                kinds.append("worker")
            if cfg.official and official:
                kinds.append("official interpreter")
            if cfg.served:
                kinds.append("policy server")
            kind = rng.choice(kinds)
            target = {"driver": [proc.pid], "worker": workers_[:1] if workers_ else [],
                      "official interpreter": official[:1] if official else [], "policy server": []}[kind]
            if kind == "policy server":
                server.kill()
                server.start()
            else:
                for pid in target:
                    try:
                        os.kill(pid, signal.SIGKILL)
                    except ProcessLookupError:
                        continue
            faults[kind] += 1
            if kind != "driver":
                continue  # the driver recovers by itself (a replaced worker) or records errors (a resume reruns)
            proc.wait()
        else:
            proc.wait()
        rdir = run_dir_of(out)
        if rdir is None:  # killed before the run existed: start it again
            shutil.rmtree(out, ignore_errors=True)
            proc = subprocess.Popen(run_args(cfg, out, workers, server), stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL, env=_env(), cwd=REPO)
            continue
        final, _ = episodes(out)
        planned = _planned(rdir)
        if proc.returncode == 0 and len(final) == planned and all(v != ("error",) for v in final.values()):
            return resumes
        resumes += 1
        port = ("--policy-arg", f"port={server.port}") if cfg.served else ()
        proc = subprocess.Popen([*CLI, "run", "--resume", str(rdir), *port], stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, env=_env(), cwd=REPO)


def valid_episodes(out: Path) -> int:
    """How many (task, trial) of the run under ``out`` have an episode stored without an error (0 before
    the run exists)."""
    rdir = run_dir_of(out)
    path = rdir / "episodes.jsonl" if rdir is not None else None
    if path is None or not path.is_file():
        return 0
    keys = set()
    for line in path.read_text().splitlines():
        try:
            e = json.loads(line)
        except ValueError:  # a line being written (or torn by a kill): not stored yet
            continue
        if e.get("error") is None:
            keys.add((e["task"], e["trial"]))
    return len(keys)


def _planned(run_dir: Path) -> int:
    cfg = json.loads((run_dir / "run.json").read_text())["config"]
    return len(cfg["tasks"]) * int(cfg["trials"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=120.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("/tmp/gdbench-soak"))
    ap.add_argument("--configs", default=",".join(c.name for c in CONFIGS),
                    help="which configurations (comma-separated): " + ", ".join(c.name for c in CONFIGS))
    args = ap.parse_args()
    chosen = [c for c in CONFIGS if c.name in args.configs.split(",")]
    unknown = set(args.configs.split(",")) - {c.name for c in CONFIGS}
    if unknown or not chosen:
        raise SystemExit(f"unknown configuration(s) {sorted(unknown)}; valid: {', '.join(c.name for c in CONFIGS)}")
    rng = random.Random(args.seed)
    root = args.out.resolve()
    shutil.rmtree(root, ignore_errors=True)
    root.mkdir(parents=True)
    server = Server()
    server.start()
    try:
        refs, spans = {}, {}
        for cfg in chosen:  # the uninterrupted references, once
            out = root / "reference" / cfg.name
            t0 = time.monotonic()
            done = subprocess.run(run_args(cfg, out, args.workers, server), capture_output=True, text=True,
                                  env=_env(), cwd=REPO, check=False)
            if done.returncode != 0:
                raise SystemExit(f"the reference run of {cfg.name} failed ({done.returncode}):\n{done.stderr[-2000:]}")
            spans[cfg.name] = time.monotonic() - t0
            refs[cfg.name], _ = episodes(out)
            print(f"reference {cfg.name}: {len(refs[cfg.name])} episodes in {spans[cfg.name]:.0f} s", flush=True)
        deadline = time.monotonic() + 60 * args.minutes
        faults: Counter = Counter()
        resumes = n_episodes = mismatches = rounds = 0
        while time.monotonic() < deadline:
            rounds += 1
            for cfg in chosen:
                out = root / f"round{rounds:03d}" / cfg.name
                episode_s = spans[cfg.name] * args.workers / max(1, len(refs[cfg.name]))
                resumes += faulted_run(cfg, out, args.workers, server, rng, faults, deadline, episode_s)
                final, dupes = episodes(out)
                bad = dupes + sum(final.get(k) != v for k, v in refs[cfg.name].items()) + len(set(final) -
                                                                                              set(refs[cfg.name]))
                mismatches += bad
                n_episodes += len(final)
                print(f"round {rounds} {cfg.name}: {len(final)} episodes, {bad} mismatches; faults so far "
                      f"{dict(faults)}", flush=True)
                if bad == 0:
                    shutil.rmtree(out)  # keep only what went wrong
                if time.monotonic() >= deadline:
                    break
    finally:
        server.stop()
    print("faults by kind: " + ", ".join(f"{k} {v}" for k, v in sorted(faults.items())))
    print(f"soak: {sum(faults.values())} faults, {resumes} resumes, {n_episodes} episodes, {mismatches} mismatches")
    sys.exit(1 if mismatches else 0)


if __name__ == "__main__":
    main()
