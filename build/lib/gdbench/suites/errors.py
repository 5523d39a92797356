"""Errors raised for bad suite files and unknown names, with "did you mean" suggestions."""

from __future__ import annotations

import difflib
from collections.abc import Iterable


def did_you_mean(name: str, choices: Iterable[str]) -> str:
    """``" (did you mean 'x'?)"`` when a close match exists, else ``""``."""
    match = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.5)
    return f" (did you mean {match[0]!r}?)" if match else ""


def choices_text(choices: Iterable[str], limit: int = 30) -> str:
    items = sorted(choices)
    shown = ", ".join(items[:limit])
    return shown + (f", ... ({len(items)} in all)" if len(items) > limit else "")


class GdbenchError(Exception):
    """Base class of gdbench's user-facing errors (the CLI prints them without a traceback)."""


class UnknownNameError(GdbenchError, KeyError):
    """An unknown suite, task, policy, object, ... name."""

    def __init__(self, what: str, name: str, choices: Iterable[str]) -> None:
        choices = list(choices)
        self.what, self.name, self.choices = what, name, choices
        super().__init__(
            f"unknown {what} {name!r}{did_you_mean(name, choices)}; valid {what}s: {choices_text(choices)}"
        )

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class SuiteFileError(GdbenchError):
    """A mistake in a suite file, located by file, task and field."""

    def __init__(self, path: str, message: str, task: str | None = None, field: str | None = None) -> None:
        self.path, self.task, self.field = path, task, field
        where = path
        if task is not None:
            where += f": task {task!r}"
        if field is not None:
            where += f": field {field!r}"
        super().__init__(f"{where}: {message}")
