"""LeRobot baselines in a grid: ``gdbench ablate --train`` trains a ``train = "lerobot:<recipe>"`` variant
with LeRobot's own ``lerobot-train`` (in ``.venv-lerobot``) on the LeRobot export of the same demos a
native variant trains on, at the same steps x batch, and scores its checkpoint through the lerobot card.

The slow test runs it end to end for real: expert demos on a procedural scene, the export, a few steps
of lerobot-train (ACT) and of the native trainer (base), one evaluated trial each, the grid and its
provenance; then that nothing is trained again, that another batch is refused, and that a training
stopped early resumes from its checkpoint.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from gdbench.errors import GdbenchError
from gdbench.paths import REPO_DIR
from gdbench.policies import lerobot as lerobot_card
from gdbench.policies import lerobot_train as lt
from gdbench.report.ablation import LEROBOT_TRAIN_KINDS, TRAIN_KINDS, load_spec

TASK = "alphabet_soup"
SPEC = """
[ablation]
name = "tiny_baselines"
suites = ["libero_object"]
switches = ["Current Reconstruction", "Future Prediction", "Rendering Branch", "Depth Branch"]

[[variants]]
name = "act"
policy = "lerobot"
train = "lerobot:act"

[[variants]]
name = "base"
policy = "gaussiandream-native"
train = "base"
"""


def gdbench(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "osmesa"), "PYOPENGL_PLATFORM": "osmesa"}
    return subprocess.run([sys.executable, "-m", "gdbench.cli", *args], capture_output=True, text=True, cwd=cwd,
                          env=env, timeout=1800, check=False)


def test_the_grid_knows_every_lerobot_recipe_and_the_native_batch() -> None:
    assert set(LEROBOT_TRAIN_KINDS) == {lt.PREFIX + r for r in lt.RECIPES}
    assert set(LEROBOT_TRAIN_KINDS) <= set(TRAIN_KINDS)
    from gdbench.cli.training import DEFAULT_BATCH
    from gdbench.models.gaussiandream.train import TrainConfig

    assert DEFAULT_BATCH == TrainConfig().batch  # equal steps are equal samples for both kinds of variant
    spec = load_spec(REPO_DIR / "ablations" / "baselines_official.toml")
    assert [v.train for v in spec.variants] == ["lerobot:act", "lerobot:diffusion", "base", "full"]
    assert spec.seeds == (0, 1) and spec.baselines == ("act", "diffusion")  # tested against the better of the two


def test_an_unknown_recipe_names_the_valid_ones(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(SPEC.replace('train = "lerobot:act"', 'train = "lerobot:pi0"'))
    with pytest.raises(GdbenchError, match=r"lerobot:act, lerobot:diffusion"):
        load_spec(path)
    with pytest.raises(GdbenchError, match="valid: lerobot:act, lerobot:diffusion"):
        lt.recipe_of("lerobot:pi0")
    assert lt.recipe_of("base") is None and lt.recipe_of("lerobot:act") == "act"
    with pytest.raises(GdbenchError, match="steps must be positive"):
        lt.LeRobotTraining("act", steps=0, batch=2, seed=0)


def test_without_train_a_variant_with_no_checkpoint_is_a_usage_error(tmp_path: Path) -> None:
    from click.testing import CliRunner

    from gdbench.cli import cli

    (tmp_path / "spec.toml").write_text(SPEC)
    res = CliRunner().invoke(cli, ["ablate", "--spec", str(tmp_path / "spec.toml"), "--out", str(tmp_path / "out")])
    assert res.exit_code == 2, res.output
    text = " ".join(res.output.split())
    assert "variant(s) 'act' (args.path), 'base' (args.checkpoint) evaluate a checkpoint trained here" in text
    assert "--train --data DEMOS" in text and not (tmp_path / "out").exists()  # before anything runs


def test_losses_are_read_at_their_steps_across_resumed_segments() -> None:
    log = ("\n# gdbench: lerobot-train ... --steps=20\nINFO step:10 smpl:40 loss:1.500 grdn:3\n"
           "INFO step:20 smpl:80 loss:1.250 grdn:2\n"
           "\n# gdbench: lerobot-train --resume=true --steps=30\nINFO step:30 smpl:120 loss:0.750 grdn:1\n")
    segments = [{"from_step": 0, "log_every": 10}, {"from_step": 20, "log_every": 10}]
    assert lt.losses(log, segments) == [{"step": 10, "loss": 1.5}, {"step": 20, "loss": 1.25},
                                        {"step": 30, "loss": 0.75}]


def test_a_checkpoint_from_elsewhere_is_not_a_training(tmp_path: Path) -> None:
    folder = tmp_path / "x" / "lerobot" / "checkpoints" / "last" / "pretrained_model"
    folder.mkdir(parents=True)
    assert lerobot_card.training_of(folder) is None  # no record beside it: run.json gets no provenance, and no warning
    (tmp_path / "x" / lt.RECORD).write_text("{}")
    assert lerobot_card.training_of(folder) == tmp_path / "x"


@pytest.mark.slow
def test_ablate_trains_a_lerobot_baseline_beside_a_native_one(tmp_path: Path) -> None:
    demos = tmp_path / "demos"
    # demos at 128 px: ACT's export and the native model (96 px) both resize them, and their policies alike
    p = gdbench("demos", "--suite", "libero_object", "--task", TASK, "--episodes", "2", "--image-size", "128",
                "--out", str(demos), cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-3000:]
    (tmp_path / "spec.toml").write_text(SPEC)
    args = ("ablate", "--spec", str(tmp_path / "spec.toml"), "--train", "--data", str(demos), "--steps", "2",
            "--batch", "2", "--trials", "1", "--task", TASK, "--workers", "1", "--out", str(tmp_path / "out"))
    p = gdbench(*args, cwd=tmp_path)
    assert p.returncode == 0, (p.stdout[-3000:], p.stderr[-3000:])
    assert "training variant act (LeRobot act by lerobot-train" in p.stdout
    assert "training variant base" in p.stdout
    out = tmp_path / "out"
    exported = list((out / "datasets" / "tiny_baselines").iterdir())
    assert len(exported) == 1 and exported[0].name.endswith("-96px")  # once, by the demos' digest and ACT's size
    assert json.loads((exported[0] / "meta" / "gdbench.json").read_text())["resized_from"] == 128
    info = json.loads((exported[0] / "meta" / "info.json").read_text())
    assert all(96 in f["shape"] and 128 not in f["shape"] for k, f in info["features"].items() if "images" in k)
    prov = {e["variant"]: e for e in json.loads((out / "ablations" / "tiny_baselines" / "provenance.json").read_text())}
    act = prov["act"]
    assert act["trained_as"] == "lerobot:act" and act["action_steps"] == 2 and act["batch"] == 2
    assert act["samples"] == 4 == prov["base"]["samples"]  # the same budget
    assert act["input_size"] == 128  # trained on 96 px frames resized from the demos' 128: the card resizes alike
    assert [d["sha256"] for d in act["data"]] == [d["sha256"] for d in prov["base"]["data"]]  # the same demos
    weights = Path(act["checkpoint"]) / "model.safetensors"
    run = json.loads((out / "runs" / "ablate-tiny_baselines-act-libero_object" / "run.json").read_text())
    assert run["config"]["policy_checkpoint"]["weights_sha256"] == act["checkpoint_sha256"] \
        == hashlib.sha256(weights.read_bytes()).hexdigest()  # the evaluated checkpoint is the trained one
    assert run["provenance"]["checkpoint_sha256"] == act["checkpoint_sha256"]
    from gdbench.policies.lerobot import LeRobotPolicy

    card = LeRobotPolicy(path=run["config"]["policy_params"]["path"])
    try:  # the suite renders the demos' 128 px, the card resizes to the checkpoint's 96 as the export did
        assert card.requirements.image_size == 128 and card.resize_to == 96
    finally:
        card.close()
    assert "lerobot:act" in (out / "ablations" / "tiny_baselines" / "grid.md").read_text()

    again = gdbench(*args, cwd=tmp_path)  # nothing trained again, the runs already complete
    assert again.returncode == 0, again.stderr[-3000:]
    assert "training variant" not in again.stdout and "1 episode already done" in again.stdout

    other = gdbench(*[a if a != "2" or args[i - 1] != "--batch" else "4" for i, a in enumerate(args)], cwd=tmp_path)
    assert other.returncode != 0
    assert "trained with another configuration (batch: 2 there, 4 now)" in other.stderr

    # a training stopped at its first checkpoint resumes there (lerobot-train --resume), and keeps one
    dataset = next((out / "datasets" / "tiny_baselines").iterdir())
    ckpt = tmp_path / "resumed"
    lt.train_lerobot(lt.LeRobotTraining("diffusion", steps=2, batch=2, seed=0), dataset, ckpt, data=[])
    folder = lt.train_lerobot(lt.LeRobotTraining("diffusion", steps=3, batch=2, seed=0), dataset, ckpt, data=[])
    record = lt.read_record(ckpt)
    assert [(s["from_step"], s["to_step"]) for s in record["segments"]] == [(0, 2), (2, 3)]
    assert lt.steps_done(ckpt) == 3 and (folder / "model.safetensors").is_file()
    assert sorted(d.name for d in (ckpt / "lerobot" / "checkpoints").iterdir()) == ["000003", "last"]
    assert "'resume': True" in (ckpt / "train.log").read_text()
