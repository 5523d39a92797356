"""The worker's entry point: ``python -u gdbench/official/worker`` in the benchmark's interpreter.

gdbench is not installed there, and importing the ``gdbench`` package would pull in its whole
environment, so the ``gdbench/official`` folder is loaded as a package of its own name
(``gdbench_official``) and the worker's modules import each other, and
:mod:`gdbench.official.wire`, relatively. The script's folder is taken off ``sys.path``: no module
of the worker is importable by a bare name.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

PACKAGE = "gdbench_official"


def _load_package() -> None:
    here = Path(__file__).resolve().parent
    if sys.path and Path(sys.path[0] or ".").resolve() == here:
        del sys.path[0]
    spec = importlib.util.spec_from_file_location(PACKAGE, here.parent / "__init__.py",
                                                  submodule_search_locations=[str(here.parent)])
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[PACKAGE] = module
    spec.loader.exec_module(module)


if __name__ == "__main__":
    _load_package()
    sys.exit(importlib.import_module(f"{PACKAGE}.worker.loop").main())
