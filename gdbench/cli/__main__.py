"""``python -m gdbench.cli``: the ``gdbench`` command."""

from gdbench.cli import main

main()
