"""Test session set-up: gdbench selects the headless GL backend before any test module imports MuJoCo."""

import gdbench.sim  # noqa: F401
