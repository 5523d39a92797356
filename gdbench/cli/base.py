"""The ``gdbench`` command group, its one error handler and shared option checks."""

from __future__ import annotations

import os
from pathlib import Path

import click

EXIT_USAGE = 2  # a user's mistake (gdbench.errors.GdbenchError.exit_code)



class _Group(click.Group):
    def invoke(self, ctx: click.Context):
        from gdbench.errors import GdbenchError

        try:
            return super().invoke(ctx)
        except GdbenchError as e:  # the one root: a message naming the problem, never a traceback
            click.echo(f"gdbench: error: {e}", err=True)
            ctx.exit(e.exit_code)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--suites-dir", type=click.Path(file_okay=False), envvar="GDBENCH_SUITES_DIR",
              help="Folder of suite files (default: the checkout's suites/).")
@click.option("--policies-dir", type=click.Path(file_okay=False), envvar="GDBENCH_POLICIES_DIR",
              help="Folder of policy cards (default: the checkout's policies/).")
def cli(suites_dir: str | None, policies_dir: str | None) -> None:
    """gdbench: seeded, resumable evaluation of manipulation policies on LIBERO-style and Meta-World suites."""
    for option, value, env in (("--suites-dir", suites_dir, "GDBENCH_SUITES_DIR"),
                               ("--policies-dir", policies_dir, "GDBENCH_POLICIES_DIR")):
        if value:
            if not Path(value).is_dir():
                raise click.BadParameter(f"{value!r} is not a folder", param_hint=option)
            os.environ[env] = value


# ---------------------------------------------------------------------------- run


def positive(ctx: click.Context, param: click.Parameter, value: int | None) -> int | None:
    if value is not None and value <= 0:
        raise click.BadParameter(f"must be a positive integer, got {value}")
    return value
