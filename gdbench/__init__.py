"""gdbench: a Gymnasium benchmark and evaluation harness for language-conditioned manipulation policies.

``gdbench.evaluate(suite=..., policy=..., tasks=..., trials=..., workers=..., out=...)`` runs an
evaluation from Python with the CLI's executor, store and resume (see :mod:`gdbench.api`);
``gdbench.load_run(run_dir)`` reads a stored one back. Both load lazily, so importing a
submodule (``gdbench.errors``, ``gdbench.suites``) pulls in nothing heavy.
"""

from __future__ import annotations

from typing import Any

__all__ = ["Run", "evaluate", "load_run"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from gdbench import api

        return getattr(api, name)
    raise AttributeError(f"module 'gdbench' has no attribute {name!r}")
