"""One error root: every error gdbench raises on purpose is a GdbenchError with an exit code."""

from __future__ import annotations

import inspect

from gdbench import errors
from gdbench.errors import GdbenchError, UnknownNameError


def test_every_error_class_has_the_one_root_and_an_exit_code() -> None:
    classes = [c for _, c in inspect.getmembers(errors, inspect.isclass) if issubclass(c, Exception)]
    assert len(classes) >= 15
    for c in classes:
        assert issubclass(c, GdbenchError), c
        assert c.exit_code in (1, 2), c
    assert errors.PolicySetupError.exit_code == 2 and errors.PolicyError.exit_code == 1
    assert issubclass(errors.PolicyError, RuntimeError) and issubclass(errors.WireError, ValueError)


def test_the_module_errors_are_typed_subclasses() -> None:
    from gdbench.policies.conventions import ConventionError
    from gdbench.policies.registry import PolicyCardError
    from gdbench.policies.remote import RemotePolicyError, ServerUnavailableError
    from gdbench.sim.metaworld_env import MetaWorldError

    for c, parent in ((ConventionError, errors.PolicySetupError), (PolicyCardError, errors.PolicySetupError),
                      (ServerUnavailableError, errors.PolicySetupError), (RemotePolicyError, errors.PolicyError),
                      (MetaWorldError, errors.FamilyError)):
        assert issubclass(c, parent), c


def test_unknown_name_suggests_and_lists() -> None:
    e = UnknownNameError("suite", "libero_spatail", ["libero_spatial", "libero_object"])
    assert str(e) == ("unknown suite 'libero_spatail' (did you mean 'libero_spatial'?); valid suites: "
                      "libero_object, libero_spatial")
    assert isinstance(e, KeyError) and e.exit_code == 2
