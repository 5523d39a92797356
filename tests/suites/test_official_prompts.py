"""Which prompt each official suite sends, from the suite files alone (no benchmark interpreter):
the base suites send the benchmark registry's language (what openpi's LIBERO client sends), the
LIBERO-PRO ``_lan`` suites the BDDL file's perturbed instruction, different for every task."""

from __future__ import annotations

import pytest

from gdbench.families import load_suite

BASES = ("libero_spatial", "libero_object", "libero_goal", "libero_10")


@pytest.mark.parametrize("base", BASES)
def test_lan_suites_send_a_perturbed_instruction(base: str) -> None:
    suite, lan = load_suite(f"official_{base}"), load_suite(f"official_{base}_lan")
    assert sorted(suite.task_names) == sorted(lan.task_names)
    for name in suite.task_names:
        mine, perturbed = suite.task(name), lan.task(name)
        assert mine.prompt_source == "registry" and mine.instruction == mine.language
        assert perturbed.prompt_source == "bddl" and perturbed.instruction == perturbed.bddl_language
        assert perturbed.language == mine.language  # the same task in the registry ...
        assert perturbed.instruction != mine.instruction, name  # ... asked for in other words


@pytest.mark.parametrize("base", (*BASES, "libero_90"))
def test_base_suites_send_the_registry_language(base: str) -> None:
    suite = load_suite(f"official_{base}")
    assert all(t.prompt_source == "registry" and t.instruction == t.language for t in suite.tasks)
