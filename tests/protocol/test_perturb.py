"""Runner-side perturbations (sensor, language) and how a run records them: pure functions of
(suite, task, trial, axis, level), the clean run untouched, the simulation untouched, clear errors."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner
from suite_copies import suite_copy

import gdbench.sim  # noqa: F401 - headless GL backend first
from gdbench.api import evaluate, prepare_run
from gdbench.cli import cli
from gdbench.errors import SettingError, SuiteFileError
from gdbench.families import load_suite
from gdbench.families.gym import make_env
from gdbench.paths import REPO_DIR
from gdbench.policies.base import Requirements, TaskInfo
from gdbench.protocol.config import RunConfig
from gdbench.protocol.episode import run_episode
from gdbench.protocol.perturb import (
    SensorStream,
    add_noise,
    blur,
    check_tasks,
    jpeg,
    jpeg_bytes,
    noisy_instruction,
    perturbed_instruction,
    sensor_stream,
)
from gdbench.protocol.results import EpisodeResult
from gdbench.suites.perturbations import Perturbation, perturbation_rng, perturbation_set

SUITE, TASK = "libero_spatial", "on_stove"


def _image(seed: int = 0, size: int = 64) -> np.ndarray:
    """A textured picture (random blocks: edges and flat areas)."""
    rng = np.random.default_rng(seed)
    blocks = rng.integers(30, 226, (size // 8, size // 8, 3), dtype=np.uint8)
    return np.repeat(np.repeat(blocks, 8, 0), 8, 1)


def _stream(level: str, trial: int = 0) -> SensorStream:
    stream = sensor_stream(load_suite(SUITE).task(TASK), trial, (Perturbation("sensor", level),))
    assert stream is not None
    return stream


# ---------------------------------------------------------------------------- sensor


def test_noise_has_the_levels_sigma_and_no_bias() -> None:
    flat = np.full((128, 128, 3), 128, np.uint8)
    out = _stream("noise").apply({"agentview_image": flat, "agentview_depth": np.ones((128, 128))}, 5, [5])
    diff = out["agentview_image"].astype(float) - 128
    assert abs(diff.std() - 12.0) < 0.3 and abs(diff.mean()) < 0.3
    assert np.array_equal(out["agentview_depth"], np.ones((128, 128)))  # depth untouched
    assert np.array_equal(add_noise(flat, 12.0, np.random.default_rng(1)), add_noise(flat, 12.0,
                                                                                       np.random.default_rng(1)))


def _high_frequency(img: np.ndarray) -> float:
    """The power of the grey image above half the Nyquist frequency."""
    g = img.astype(float).mean(-1)
    power = np.abs(np.fft.fft2(g - g.mean())) ** 2
    f = np.hypot(*np.meshgrid(np.fft.fftfreq(g.shape[0]), np.fft.fftfreq(g.shape[1]), indexing="ij"))
    return float(power[f > 0.25].sum())


def test_blur_removes_high_frequencies() -> None:
    img = _image()
    out = _stream("blur").apply({"agentview_image": img}, 0, [0])["agentview_image"]
    assert out.shape == img.shape and out.dtype == np.uint8
    assert _high_frequency(out) < 0.1 * _high_frequency(img)
    assert abs(out.astype(float).mean() - img.astype(float).mean()) < 2.0  # the picture, blurred
    assert np.array_equal(out, blur(img, 1.5))


def test_jpeg_recompresses() -> None:
    img = _image()
    rng = np.random.default_rng(0)
    img = np.clip(img.astype(int) + rng.integers(-20, 20, img.shape), 0, 255).astype(np.uint8)
    out = _stream("jpeg").apply({"agentview_image": img}, 0, [0])["agentview_image"]
    assert out.shape == img.shape and out.dtype == np.uint8 and not np.array_equal(out, img)
    data = jpeg_bytes(img, 20)
    assert data[:2] == b"\xff\xd8" and len(data) < img.nbytes / 4  # a JPEG, and a small one
    assert np.array_equal(out, jpeg(img, 20))
    assert np.abs(out.astype(float) - img).mean() < 25  # still the picture


def test_dropped_frames_repeat_the_previous_query() -> None:
    stream = _stream("dropped_frames")
    shown = []
    for k in range(200):
        obs = {"observation/image": _image(k, 16), "observation/state": np.full(8, k)}
        out = stream.apply(obs, 5 * k, [5 * k], ("observation/image", "observation/wrist_image"))
        assert np.array_equal(out["observation/state"], np.full(8, k))  # only images repeat
        shown.append(out["observation/image"])
    dropped = [s // 5 for s in stream.dropped]
    assert 0 not in dropped and 40 < len(dropped) < 80  # p = 0.3 of 200 queries
    for k in range(1, 200):
        if k in dropped:
            assert np.array_equal(shown[k], shown[k - 1])
        else:
            assert np.array_equal(shown[k], _image(k, 16))
    assert stream.detail()["dropped_steps"] == stream.dropped and stream.detail()["drop_p"] == 0.3


def test_a_history_frame_is_degraded_as_the_frame_of_its_step() -> None:
    stream = _stream("noise")
    frames = {s: _image(s) for s in (0, 5, 10, 15)}
    a = stream.apply({"agentview_image": np.stack([frames[0], frames[5], frames[10]])}, 10, [0, 5, 10])
    b = stream.apply({"agentview_image": np.stack([frames[5], frames[10], frames[15]])}, 15, [5, 10, 15])
    assert np.array_equal(a["agentview_image"][1], b["agentview_image"][0])
    assert np.array_equal(a["agentview_image"][2], b["agentview_image"][1])
    assert not np.array_equal(a["agentview_image"][2] - frames[10], b["agentview_image"][2] - frames[15])


def test_trials_get_their_own_noise() -> None:
    img = _image()
    outs = [_stream("noise", trial).apply({"agentview_image": img}, 0, [0])["agentview_image"] for trial in (0, 0, 1)]
    assert np.array_equal(outs[0], outs[1]) and not np.array_equal(outs[0], outs[2])


# ---------------------------------------------------------------------------- language


def test_paraphrase_is_one_of_the_tasks_and_fixed_per_trial() -> None:
    task = load_suite(SUITE).task(TASK)
    lang = (Perturbation("language", "paraphrase"),)
    told = [perturbed_instruction(task, trial, task.instruction, lang) for trial in range(20)]
    assert all(text in task.paraphrases for text, _ in told)
    assert len({text for text, _ in told}) > 1  # drawn per trial
    assert told[3] == perturbed_instruction(task, 3, task.instruction, lang)
    text, detail = told[0]
    assert detail["language=paraphrase"]["instruction"] == text
    assert task.paraphrases[detail["language=paraphrase"]["paraphrase"]] == text


def test_kitchen_paraphrases_name_the_trials_object() -> None:
    task = load_suite("robocasa_h50").task("PnPCounterToCab")
    for trial in (0, 3):
        concrete = task.for_trial(trial)
        kind = concrete.instruction.split()[2]  # "pick the <kind> from ..."
        assert concrete.paraphrases and all(kind in p and "{" not in p for p in concrete.paraphrases)


def test_templated_noise() -> None:
    text = "pick up the black bowl on the stove and place it on the plate"
    rng = perturbation_rng(SUITE, TASK, 0, "language", "noise")
    noisy, what = noisy_instruction(text, rng)
    assert noisy != text and what["typo"] and what["filler"] in noisy.lower()
    assert noisy == noisy_instruction(text, perturbation_rng(SUITE, TASK, 0, "language", "noise"))[0]
    others = {noisy_instruction(text, perturbation_rng(SUITE, TASK, t, "language", "noise"))[0] for t in range(10)}
    assert len(others) > 5
    assert sorted(noisy.lower().split()) != sorted(text.split())  # a typo, not only case and filler


def test_paraphrase_needs_paraphrases() -> None:
    task = load_suite(SUITE).task(TASK)
    bare = dataclasses.replace(task, paraphrases=())
    with pytest.raises(SettingError, match=rf"no paraphrases for task {TASK}"):
        check_tasks(perturbation_set(["language=paraphrase"]), [bare])
    check_tasks(perturbation_set(["language=noise"]), [bare])


def _suite_text(**edit: str) -> str:
    text = (REPO_DIR / "suites" / f"{SUITE}.toml").read_text()
    for old, new in edit.items():
        text = text.replace(old, new, 1)
    return text


@pytest.mark.parametrize(("old", "new", "message"), [
    ('paraphrases = [\n    "grab', 'paraphrases = [\n    "",\n    "grab', "expected a non-empty string"),
    ('paraphrases = [\n    "grab the black bowl that', ('paraphrases = [\n    "pick up the black bowl between the plate and '
     'the ramekin and place it on the plate",\n    "grab the black bowl that'), "the same as the instruction"),
    (('paraphrases = [\n    "grab the black bowl that sits between the plate and the ramekin and put it on the plate",\n'
      '    "take the black bowl located between the ramekin and the plate and set it on the plate",\n'
      '    "move the black bowl between the plate and the ramekin onto the plate",\n]'),
     'paraphrases = "grab the black bowl"', "expected list"),
])
def test_bad_paraphrases_name_the_task_and_field(tmp_path: Path, old: str, new: str, message: str) -> None:
    path = tmp_path / f"{SUITE}.toml"
    path.write_text(_suite_text(**{old: new}))
    with pytest.raises(SuiteFileError, match=message) as e:
        load_suite(str(path))
    assert "between_plate_ramekin" in str(e.value) and "paraphrases" in str(e.value)


# ---------------------------------------------------------------------------- determinism in another process

PROBE = """
import hashlib, sys, numpy as np
from gdbench.families import load_suite
from gdbench.protocol.perturb import perturbed_instruction, sensor_stream
from gdbench.suites.perturbations import perturbation_set
task = load_suite("libero_spatial").task("on_stove")
for trial in (0, 1):
    ps = perturbation_set(["sensor=noise", "language=noise"])
    img = np.arange(64 * 64 * 3, dtype=np.uint8).reshape(64, 64, 3)
    out = sensor_stream(task, trial, ps).apply({"agentview_image": img}, 7, [7])["agentview_image"]
    print(hashlib.sha256(out.tobytes()).hexdigest(), perturbed_instruction(task, trial, task.instruction, ps)[0])
"""


def test_same_trial_same_perturbation_in_another_process() -> None:
    there = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, check=True,
                           timeout=120).stdout.splitlines()
    task = load_suite(SUITE).task(TASK)
    here = []
    for trial in (0, 1):
        ps = perturbation_set(["sensor=noise", "language=noise"])
        img = np.arange(64 * 64 * 3, dtype=np.uint8).reshape(64, 64, 3)
        out = sensor_stream(task, trial, ps).apply({"agentview_image": img}, 7, [7])["agentview_image"]  # type: ignore[union-attr]
        here.append(f"{hashlib.sha256(out.tobytes()).hexdigest()} "
                    f"{perturbed_instruction(task, trial, task.instruction, ps)[0]}")
    assert there == here
    assert here[0] != here[1]


# ---------------------------------------------------------------------------- real episodes


class SeeingPolicy:
    """Acts from its own seed (never from what it sees), keeping what it was sent and told."""

    def __init__(self) -> None:
        self.requirements = Requirements(cameras=("agentview",), image_size=32, history=(10, 5, 0), replan_every=5,
                                         convention="gdbench")
        self.seen: list[dict[str, Any]] = []
        self.told = ""

    def reset(self, task: TaskInfo) -> None:
        self.rng, self.told = np.random.default_rng(task.seed), task.instruction
        self.seen = []

    def act(self, obs: dict[str, Any]) -> np.ndarray:
        self.seen.append(obs)
        a = self.rng.uniform(-0.5, 0.5, (5, 7))
        a[:, 6] = -1
        return a


@pytest.fixture(scope="module")
def env():
    e = make_env(SUITE, TASK, cameras=("agentview",), image_size=32, privileged=True)
    e.max_episode_steps = e.task.settle_steps + 20
    yield e
    e.close()


def test_perturbed_episode_sees_and_is_told_otherwise_and_moves_alike(env) -> None:
    task = load_suite(SUITE).task(TASK)
    clean_pol, pert_pol = SeeingPolicy(), SeeingPolicy()
    clean = run_episode(env, clean_pol, task, 2, "seeing")
    ps = perturbation_set(["sensor=noise", "language=paraphrase"])
    pert = run_episode(env, pert_pol, task, 2, "seeing", perturbations=ps)
    assert clean.error is None and pert.error is None, (clean.error, pert.error)
    # the clean episode: nothing recorded, told the task's instruction
    assert clean.perturbations == () and clean.perturbation_detail == {} and clean_pol.told == task.instruction
    assert all(o["instruction"] == task.instruction for o in clean_pol.seen)
    # the simulation is untouched: same actions, same final state
    assert pert.final_state_hash == clean.final_state_hash and np.array_equal(pert.actions, clean.actions)
    assert pert.init_state_hash == clean.init_state_hash
    # told a paraphrase, everywhere, and recorded
    assert pert.instruction in task.paraphrases and pert_pol.told == pert.instruction
    assert all(o["instruction"] == pert.instruction for o in pert_pol.seen)
    assert pert.perturbations == ("language=paraphrase", "sensor=noise")
    assert pert.perturbation_detail["sensor=noise"]["sigma"] == 12.0
    assert pert.perturbation_detail["language=paraphrase"]["instruction"] == pert.instruction
    # each image is the clean one with noise; a history frame keeps its noise from query to query
    for c, p in zip(clean_pol.seen, pert_pol.seen, strict=True):
        diff = p["agentview_image"].astype(float) - c["agentview_image"]
        assert 8 < diff.std() < 14
    for k in range(1, len(pert_pol.seen)):
        assert np.array_equal(pert_pol.seen[k]["agentview_image"][1], pert_pol.seen[k - 1]["agentview_image"][2])
    back = EpisodeResult.from_json(json.loads(json.dumps(pert.to_json())))
    assert back.perturbations == pert.perturbations and back.perturbation_detail == pert.perturbation_detail


def test_the_scripted_expert_ignores_the_instruction(env) -> None:
    from gdbench.policies.registry import load_card, make_policy
    from gdbench.protocol.episode import task_info

    task = load_suite(SUITE).task(TASK)
    env.restore_trial({"trial": 0})
    obs = env.observe(cameras=())
    info = task_info(task, 0, 0, env.task_facts())
    acts = []
    for text in (info.instruction, "pick up the ramekin and put it in the basket", ""):
        expert = make_policy(load_card("scripted"))
        expert.reset(dataclasses.replace(info, instruction=text))
        acts.append(expert.act(dict(obs, instruction=text)))
    assert all(np.array_equal(a, acts[0]) for a in acts)


# ---------------------------------------------------------------------------- the run


def _copy(tmp: Path, max_steps: int = 12) -> Path:
    """``libero_spatial`` with a short budget, beside a copy of its init states."""
    return suite_copy(tmp, SUITE, max_steps=max_steps)


def test_run_records_perturbations_and_resume_keeps_them(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("GDBENCH_SUITES_DIR", raising=False)
    path = _copy(tmp_path / "suites")
    run = evaluate(str(path), "noop", tasks=[TASK], trials=1, workers=1, out=tmp_path / "out", run_id="p",
                   perturb=["sensor=blur", "language=noise"])
    (ep,) = run.records
    assert ep.error is None, ep.error
    assert run.config.perturbations == ("language=noise", "sensor=blur")
    stored = json.loads((run.run_dir / "run.json").read_text())["config"]
    assert stored["perturbations"] == ["language=noise", "sensor=blur"]
    line = json.loads((run.run_dir / "episodes.jsonl").read_text().splitlines()[0])
    assert line["perturbations"] == ["language=noise", "sensor=blur"]
    assert line["instruction"] == line["perturbation_detail"]["language=noise"]["instruction"] != \
        load_suite(SUITE).task(TASK).instruction
    # a resume keeps them (not given) and refuses others
    again = prepare_run(resume=run.run_dir, out=tmp_path / "out")
    assert again.config.perturbations == run.config.perturbations and not again.jobs
    again.store.release()
    same = prepare_run(resume=run.run_dir, out=tmp_path / "out", perturb=["sensor=blur", "language=noise"])
    same.store.release()
    with pytest.raises(SettingError, match=r"keeps its perturbations \(language=noise, sensor=blur\)"):
        prepare_run(resume=run.run_dir, out=tmp_path / "out", perturb=["sensor=jpeg"])
    with pytest.raises(SettingError, match="keeps its perturbations"):
        prepare_run(resume=run.run_dir, out=tmp_path / "out", perturb=[])
    # the jobs of a new run carry them to the workers
    fresh = prepare_run(str(path), "noop", tasks=[TASK], trials=2, workers=1, out=tmp_path / "out",
                        perturb=["sensor=noise"])
    assert {j.perturbations for j in fresh.jobs} == {("sensor=noise",)}
    fresh.store.release()


def test_older_files_read_back_clean() -> None:
    cfg = RunConfig.from_json({"suite": SUITE, "tasks": [TASK], "trials": 1, "policy": "x"})
    assert cfg.perturbations == ()
    ep = EpisodeResult.from_json({"suite": SUITE, "suite_version": "1", "task": TASK, "trial": 0, "seed": 0,
                                  "init_state_hash": "", "policy": "x", "policy_seed": 0, "success": False,
                                  "steps": 0})
    assert ep.perturbations == () and ep.perturbation_detail == {}
    clean = ep.to_json()
    assert clean["perturbations"] == () or clean["perturbations"] == []


@pytest.mark.parametrize(("args", "fragments"), [
    (["--perturb", "camera"], ["AXIS=LEVEL", "valid axes: camera"]),
    (["--perturb", "cmaera=small"], ["unknown perturbation axis 'cmaera'", "did you mean 'camera'"]),
    (["--perturb", "sensor=loud"], ["unknown level 'loud'", "valid levels: blur, dropped_frames, jpeg, noise"]),
    (["--perturb", "sensor=noise", "--perturb", "sensor=blur"], ["'sensor' given more than once"]),
])
def test_bad_perturb_exits_2_naming_the_choices(tmp_path: Path, args: list[str], fragments: list[str]) -> None:
    res = CliRunner().invoke(cli, ["run", "--suite", SUITE, "--task", TASK, "--trials", "1", "--policy", "noop",
                                   "--out", str(tmp_path), *args])
    assert res.exit_code == 2, res.output
    assert "--perturb" in res.output
    for f in fragments:
        assert f in res.output, (f, res.output)
    assert not (tmp_path / "runs").exists()  # nothing created


def test_an_axis_the_family_does_not_define_is_refused(tmp_path: Path) -> None:
    with pytest.raises(SettingError, match=r"not defined for suite 'official_libero_spatial'.*valid axes there: "
                                           r"object_shift, language, sensor"):
        prepare_run("official_libero_spatial", "noop", trials=1, workers=1, out=tmp_path, perturb=["camera=small"])


def test_ablation_variants_carry_perturbations(tmp_path: Path) -> None:
    from gdbench.protocol.request import EvalRequest
    from gdbench.report.ablation import load_spec
    from gdbench.suites.perturbations import AXES

    spec = load_spec(REPO_DIR / "ablations" / "robustness.toml", EvalRequest.variant_settings())
    assert spec.variants[0].perturb == ()
    assert {v.perturb for v in spec.variants[1:]} == {(f"{a}={lv}",) for a in AXES for lv in AXES[a].levels}
    bad = tmp_path / "bad.toml"
    bad.write_text((REPO_DIR / "ablations" / "robustness.toml").read_text().replace('"sensor=jpeg"', '"sensor=jpg"'))
    res = CliRunner().invoke(cli, ["ablate", "--spec", str(bad), "--out", str(tmp_path)])
    assert res.exit_code == 2 and "variant 'sensor-jpeg'" in res.output and "did you mean 'jpeg'" in res.output, \
        res.output
    assert not (tmp_path / "runs").exists()
