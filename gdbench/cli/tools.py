"""``gdbench serve``, ``gdbench list``, ``gdbench plan`` and ``gdbench doctor``."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable

import click

from gdbench.cli.base import cli
from gdbench.errors import count


@cli.command()
@click.option("--policy", "policy_name", required=True, help="Policy card name, card .toml or module:factory.")
@click.option("--policy-arg", "policy_args", multiple=True, metavar="KEY=VALUE", help="Override a card parameter.")
@click.option("--policy-seed", type=int, default=0, show_default=True, help="Seed the policy is built with.")
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Address to bind (0.0.0.0 to accept other machines; then set an API key).")
@click.option("--port", type=click.IntRange(0, 65535), default=8000, show_default=True,
              help="Port (0 picks a free one and prints it).")
@click.option("--api-key", envvar="GDBENCH_API_KEY", default="", help="Require 'Authorization: Api-Key KEY' "
              "(default: $GDBENCH_API_KEY; none when unset).")
@click.option("--max-frame-mb", type=click.FloatRange(min=0.001), default=16.0, show_default=True,
              help="Largest request frame accepted, in MiB (a larger one closes its connection, code 1009).")
@click.option("--max-connections", type=click.IntRange(min=1), default=64, show_default=True,
              help="Connections served at once (more are refused with HTTP 503).")
@click.option("--max-batch", type=click.IntRange(min=1), default=1, show_default=True,
              help="Answer up to this many connections' queries with one act_batch call (policies with act_batch).")
@click.option("--max-wait-ms", type=click.FloatRange(min=0.0), default=5.0, show_default=True,
              help="With --max-batch: how long the first query of a batch waits for others.")
def serve(policy_name: str, policy_args: tuple[str, ...], policy_seed: int, host: str, port: int,
          api_key: str, max_frame_mb: float, max_connections: int, max_batch: int, max_wait_ms: float) -> None:
    """Serve a gdbench policy over the openpi / GaussianDream websocket protocol (and /healthz)."""
    import signal
    import threading

    from gdbench.errors import GdbenchError
    from gdbench.policies.registry import load_card, make_policy, parse_policy_args
    from gdbench.policies.server import PolicyServer

    card = load_card(policy_name).with_overrides(parse_policy_args(policy_args))
    try:
        server = PolicyServer(lambda: make_policy(card, seed=policy_seed), card.name, card.adapter, host, port,
                              api_key, max_frame=int(max_frame_mb * 2**20), max_connections=max_connections,
                              max_batch=max_batch, max_wait_ms=max_wait_ms)
    except OSError as e:
        raise GdbenchError(f"cannot listen on {host}:{port}: {e.strerror or e}") from None
    conv = server.requirements.convention
    click.echo(f"serving policy {card.name} ({card.adapter}, convention {conv}) on ws://{server.host}:{server.port}"
               f" (health: http://{server.host}:{server.port}/healthz"
               + (", API key required)" if api_key else ")")
               + (f"; batches of up to {max_batch} queries, waiting {max_wait_ms:g} ms" if max_batch > 1 else ""),
               err=False)
    if host not in ("127.0.0.1", "localhost", "::1") and not api_key:
        click.echo(f"warning: listening on {host} without an API key: anyone who reaches it can query the policy",
                   err=True)
    sys.stdout.flush()
    signal.signal(signal.SIGTERM, lambda *_: threading.Thread(target=server.shutdown, daemon=True).start())
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        server.shutdown()
    click.echo(f"stopped after {count(server.requests, 'request')}")


# ---------------------------------------------------------------------------- report


@cli.group("list")
def list_() -> None:
    """What exists: suites, tasks, policies."""


@list_.command("suites")
def list_suites() -> None:
    from gdbench.families import available_suites, load_suite

    names = available_suites()
    width = max((len(n) for n in names), default=0)
    for name in names:
        s = load_suite(name)
        click.echo(f"{name:{width}s} {count(len(s.tasks), 'task'):>9s}  budget {s.max_steps:4d} steps  {s.description}")


@list_.command("tasks")
@click.option("--suite", "suite_name", required=True, help="Suite name.")
def list_tasks(suite_name: str) -> None:
    from gdbench.families import load_suite

    s = load_suite(suite_name)
    width = max(len(t.name) for t in s.tasks)
    for t in s.tasks:
        click.echo(f"{t.name:{width}s} {t.instruction}")


@list_.command("policies")
def list_policies() -> None:
    from gdbench.policies.registry import available_policies, load_card

    for name in available_policies():
        c = load_card(name)
        click.echo(f"{name:21s} adapter={c.adapter:21s} {c.description}")


# ---------------------------------------------------------------------------- plan


@cli.command()
@click.option("--suite", "suites", multiple=True, help="Suite(s) (default: all).")
@click.option("--verify", "mode", flag_value="verify", default=True, help="Regenerate and compare (default).")
@click.option("--write", "mode", flag_value="write", help="Regenerate and overwrite the frozen init states.")
def plan(suites: tuple[str, ...], mode: str) -> None:
    """Frozen init states: verify (regenerate and compare) or write them."""
    from gdbench.families import available_suites, load_suite
    from gdbench.families.init_states import verify_suite_states, write_suite_states

    names = list(suites) or available_suites()
    bad = 0
    for k, name in enumerate(names, start=1):
        s = load_suite(name)
        if mode == "write":
            path = write_suite_states(s, progress=lambda t, n=name: click.echo(f"  {n}/{t}"))
            click.echo(f"wrote {count(len(s.tasks), 'task')} x {count(s.trials, 'init state')} of {name}; "
                       f"manifest {path}")
            continue
        # regenerating a suite's states takes seconds per task: say on stderr what is being verified
        click.echo(f"verifying {name} (suite {k} of {len(names)}): {count(len(s.tasks), 'task')} x "
                   f"{count(s.trials, 'trial')}", err=True)
        diffs = verify_suite_states(s, progress=_task_progress(name, len(s.tasks)))
        if diffs:
            bad += len(diffs)
            for d in diffs:
                where = f"{name}/{d.task}" + (f" trial {d.trial}" if d.trial is not None else "")
                click.echo(f"DIFFERENT {where}: {d.message}")
        else:
            click.echo(f"ok {name}: {count(len(s.tasks), 'task')} x {count(s.trials, 'trial')} identical to the "
                       f"committed states")
    if bad:
        sys.exit(1)


def _task_progress(suite: str, total: int) -> Callable[[str], None]:
    """A progress callback printing ``suite: 3/10 tasks verified (task)`` on stderr as each task ends."""
    done = 0

    def progress(task: str) -> None:
        nonlocal done
        done += 1
        click.echo(f"  {suite}: {done}/{total} tasks verified ({task})", err=True)

    return progress


# ---------------------------------------------------------------------------- doctor


@cli.command()
def doctor() -> None:
    """Report the GL backend, versions, and a test render."""
    from gdbench.sim.gl import select_backend

    choice = select_backend()
    click.echo(f"GL backend: {choice.backend} ({choice.reason})")
    from gdbench.protocol.store import collect_versions

    for k, v in collect_versions().items():
        click.echo(f"  {k:10s} {v}")
    import mujoco
    import numpy as np

    t0 = time.perf_counter()
    try:
        m = mujoco.MjModel.from_xml_string(
            '<mujoco><worldbody><light pos="0 0 2"/><geom type="box" size=".2 .2 .2" rgba="1 0 0 1"/>'
            '<camera name="c" pos="0 -1 0.3" xyaxes="1 0 0 0 0.3 1"/></worldbody></mujoco>')
        r = mujoco.Renderer(m, 64, 64)
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        r.update_scene(d, camera="c")
        img = r.render()
        r.close()
    except Exception as e:  # noqa: BLE001 - doctor reports, it does not crash
        click.echo(f"test render: FAILED ({type(e).__name__}: {e})")
        click.echo(f"hint: {choice.hint()}")
        sys.exit(1)
    red = float(np.mean(img[..., 0] > 128))
    click.echo(f"test render: ok, 64x64 in {1000 * (time.perf_counter() - t0):.0f} ms, red box covers {red:.0%}")
    _official_benchmark()
    click.echo(json.dumps({"backend": choice.backend, "render_ok": True}))


def _official_benchmark() -> None:
    """Whether the official LIBERO benchmark's interpreter is there, and its versions."""
    from gdbench.errors import GdbenchError
    from gdbench.official.client import benchmark_versions, libero_python

    try:
        python = libero_python()
        versions = benchmark_versions()
    except GdbenchError as e:
        click.echo(f"official LIBERO benchmark: unavailable ({e})")
        return
    click.echo(f"official LIBERO benchmark: {python}")
    for k, v in versions.items():
        click.echo(f"  {k:20s} {v}")
