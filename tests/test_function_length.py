"""The core path stays readable: no function in gdbench.api, gdbench.protocol, gdbench.cli or gdbench.families
is over 60 lines (its decorators not counted, its docstring counted). A longer one is split into named steps."""

from __future__ import annotations

import ast
from pathlib import Path

import gdbench

ROOT = Path(gdbench.__file__).parent
LIMIT = 60
CORE = ("api.py", "protocol", "cli", "families")


def long_functions(paths: list[Path], limit: int = LIMIT) -> list[str]:
    """``path:line name (n lines)`` of every function in ``paths`` over ``limit`` lines."""
    out = []
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1  # type: ignore[operator]
                if n > limit:
                    out.append(f"{path.name}:{node.lineno} {node.name} ({n} lines)")
    return out


def core_files() -> list[Path]:
    files: list[Path] = []
    for part in CORE:
        p = ROOT / part
        files += [p] if p.is_file() else sorted(p.rglob("*.py"))
    return files


def test_no_core_function_is_over_60_lines() -> None:
    files = core_files()
    assert len(files) > 20  # the packages are found
    assert long_functions(files) == []


def test_the_check_finds_a_long_function(tmp_path: Path) -> None:
    long = tmp_path / "long.py"
    long.write_text("def f():\n" + "    x = 1\n" * 59 + "\n\ndef g():\n" + "    x = 1\n" * 60)
    assert long_functions([long]) == ["long.py:63 g (61 lines)"]
