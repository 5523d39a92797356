"""Suite files (gdbench.suites.spec): the shipped suites load, malformed files fail with located errors.

No simulator: only the TOML loader and its validation run here.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from gdbench.errors import GdbenchError, SuiteFileError, UnknownNameError
from gdbench.families import available_suites, load_suite
from gdbench.paths import suites_dir

SUITES = suites_dir()

# (suite, step budget, instruction pattern)
SHIPPED = [
    ("libero_spatial", 220, re.compile(r"^pick up the black bowl .+ and place it on the plate$")),
    ("libero_object", 280, re.compile(r"^pick up the [a-z ]+ and place it in the basket$")),
]


@pytest.mark.parametrize(("name", "budget", "pattern"), SHIPPED, ids=[s[0] for s in SHIPPED])
def test_shipped_suite_loads(name: str, budget: int, pattern: re.Pattern[str]) -> None:
    assert (SUITES / f"{name}.toml").is_file(), f"{name}.toml is missing from {SUITES}"
    suite = load_suite(name)
    assert suite.name == name
    assert name in available_suites()
    assert len(suite.tasks) == 10
    assert len(set(suite.task_names)) == 10
    assert suite.max_steps == budget
    assert suite.settle_steps == 10
    assert suite.trials == 50
    for i, t in enumerate(suite.tasks):
        assert t.suite == name
        assert t.index == i
        assert t.max_steps == budget
        assert t.settle_steps == 10
        assert t.trials == 50
        assert pattern.match(t.instruction), (t.name, t.instruction)
        assert t.goal, t.name
        assert t.env_id == f"gdbench/{name}-{t.name}-v0"
        # every goal names objects of the task
        names = {o.name for o in t.objects}
        for p in t.goal:
            assert p.subject in names and p.target in names
    # instructions identify the task: no two tasks share one
    assert len({t.instruction for t in suite.tasks}) == 10


def test_spatial_goal_and_fixtures() -> None:
    suite = load_suite("libero_spatial")
    for t in suite.tasks:
        assert [p.text for p in t.goal] == ["On(black_bowl_1, plate.top)"]
        fixtures = {o.name for o in t.objects if o.fixture}
        assert fixtures == {"wooden_cabinet", "flat_stove"}
    assert "black bowl" in suite.task("table_center").instruction


def test_object_goals_use_basket() -> None:
    suite = load_suite("libero_object")
    for t in suite.tasks:
        assert len(t.goal) == 1
        p = t.goal[0]
        assert (p.name, p.target, p.region) == ("In", "basket", "inside")
        assert p.subject == t.name


def test_load_by_path_equals_load_by_name() -> None:
    a = load_suite("libero_spatial")
    b = load_suite(SUITES / "libero_spatial.toml")
    assert a.tasks == b.tasks


# ----------------------------------------------------------------------------- malformed files

VALID = """\
[suite]
name = "mini"
version = "1"
max_steps = 100
settle_steps = 5
trials = 3

[fixtures]
flat_stove = { kind = "flat_stove", pose = [0.02, -0.31, 0.0] }

[[tasks]]
name = "first"
instruction = "pick up the black bowl and place it on the plate"
goal = ["On(black_bowl_1, plate)"]
[tasks.objects]
plate = { kind = "plate", x = [-0.15, -0.12], y = [-0.01, 0.01] }
black_bowl_1 = { kind = "black_bowl", x = [0.02, 0.05], y = [-0.01, 0.01] }

[[tasks]]
name = "second"
instruction = "pick up the black bowl on the stove and place it on the plate"
goal = ["On(black_bowl_1, plate)"]
[tasks.objects]
plate = { kind = "plate", x = [-0.15, -0.12], y = [-0.01, 0.01] }
black_bowl_1 = { kind = "black_bowl", on = "flat_stove" }
"""


def write(tmp_path: Path, text: str, name: str = "mini.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_valid_base_file_loads(tmp_path: Path) -> None:
    """The base of the malformed variants below is itself valid (so each variant fails for its edit)."""
    suite = load_suite(write(tmp_path, VALID))
    assert suite.name == "mini"
    assert suite.task_names == ["first", "second"]
    assert suite.max_steps == 100 and suite.settle_steps == 5 and suite.trials == 3
    assert suite.task("second").object("black_bowl_1").placement.on == "flat_stove.top"
    assert suite.task("first").object("black_bowl_1").placement.x == (0.02, 0.05)


# (id, old text, new text, task, field, message fragments)
MALFORMED = [
    ("unknown_kind",
     'black_bowl_1 = { kind = "black_bowl", x = [0.02, 0.05]',
     'black_bowl_1 = { kind = "black_bowel", x = [0.02, 0.05]',
     "first", "objects.black_bowl_1.kind", ["unknown object kind 'black_bowel'", "did you mean 'black_bowl'"]),
    ("unknown_predicate",
     ('goal = ["On(black_bowl_1, plate)"]\n[tasks.objects]\nplate = { kind = "plate", x = [-0.15, -0.12], '
     'y = [-0.01, 0.01] }\nblack_bowl_1 = { kind = "black_bowl", on'),
     ('goal = ["Onn(black_bowl_1, plate)"]\n[tasks.objects]\nplate = { kind = "plate", x = [-0.15, -0.12], '
     'y = [-0.01, 0.01] }\nblack_bowl_1 = { kind = "black_bowl", on'),
     "second", "goal[0]", ["unknown predicate 'Onn'", "did you mean 'On'"]),
    ("goal_unknown_object",
     ('goal = ["On(black_bowl_1, plate)"]\n[tasks.objects]\nplate = { kind = "plate", x = [-0.15, -0.12], '
     'y = [-0.01, 0.01] }\nblack_bowl_1 = { kind = "black_bowl", x'),
     ('goal = ["On(black_bowl_1, plat)"]\n[tasks.objects]\nplate = { kind = "plate", x = [-0.15, -0.12], '
     'y = [-0.01, 0.01] }\nblack_bowl_1 = { kind = "black_bowl", x'),
     "first", "goal[0]", ["unknown object 'plat'", "did you mean 'plate'"]),
    ("empty_region",
     'black_bowl_1 = { kind = "black_bowl", x = [0.02, 0.05]',
     'black_bowl_1 = { kind = "black_bowl", x = [0.1, 0.0]',
     "first", "objects.black_bowl_1.x", ["empty region"]),
    ("duplicate_task",
     'name = "second"',
     'name = "first"',
     "first", "name", ["duplicate task name"]),
]


@pytest.mark.parametrize(("old", "new", "task", "field", "fragments"), [m[1:] for m in MALFORMED],
                         ids=[m[0] for m in MALFORMED])
def test_malformed_suite_file(tmp_path: Path, old: str, new: str, task: str, field: str,
                              fragments: list[str]) -> None:
    assert VALID.count(old) == 1, "test bug: the edit must apply to exactly one place"
    path = write(tmp_path, VALID.replace(old, new))
    with pytest.raises(SuiteFileError) as ei:
        load_suite(path)
    e = ei.value
    msg = str(e)
    assert str(path) in msg
    assert f"task {task!r}" in msg
    assert f"field {field!r}" in msg
    for frag in fragments:
        assert frag in msg, msg
    assert e.path == str(path) and e.task == task and e.field == field
    assert isinstance(e, GdbenchError)


def test_invalid_toml_names_the_file(tmp_path: Path) -> None:
    path = write(tmp_path, VALID.replace('name = "first"', 'name = "first'), "broken.toml")
    with pytest.raises(SuiteFileError) as ei:
        load_suite(path)
    msg = str(ei.value)
    assert str(path) in msg
    assert "not valid TOML" in msg


def test_missing_suite_file_path(tmp_path: Path) -> None:
    path = tmp_path / "absent.toml"
    with pytest.raises(SuiteFileError, match=re.escape(str(path))):
        load_suite(path)


def test_unknown_suite_name_suggests() -> None:
    with pytest.raises(UnknownNameError) as ei:
        load_suite("libero_spatil")
    msg = str(ei.value)
    assert "'libero_spatil'" in msg
    assert "did you mean 'libero_spatial'" in msg
    assert isinstance(ei.value, KeyError)  # also a KeyError, but without KeyError's quoting
    assert not msg.startswith('"')


def test_unknown_task_name_suggests() -> None:
    suite = load_suite("libero_spatial")
    with pytest.raises(UnknownNameError, match="did you mean 'table_center'"):
        suite.task("table_centre")
