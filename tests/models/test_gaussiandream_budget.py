"""The native training path's contract, on synthetic demo files (fast): the variants build what the
paper defines (base without Z or decoder, z without decoder, blind without encoder), every variant
gets the same action-loss steps and schedule (Stage I on top), resume is exact across Stage I,
row A's colour goes through Z, the batched loader equals the per-sample reference, clean DART
labels are read, provenance (hashes that follow the files, old checkpoints answering unknown,
no torch needed), the device check and the ablation's choice of training variant."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import click
import numpy as np
import pytest
import torch
from synthetic_demos import INSTRUCTION, write_demo_file

from gdbench.cli.training import check_device, train_ablation_variant
from gdbench.models.gaussiandream.config import GDConfig
from gdbench.models.gaussiandream.data import DemoData, chained_scene_flow
from gdbench.models.gaussiandream.provenance import provenance
from gdbench.models.gaussiandream.train import VARIANTS, TrainConfig, Trainer, load_data, train
from gdbench.policies.base import TaskInfo
from gdbench.policies.native import NativeGaussianDream

TINY = GDConfig(image_size=32, grid=2, temporal_width=32, prefix_width=32, layers=1, heads=2,
                encoder_channels=(8, 16, 16), expert_width=32, expert_layers=1, decoder_channels=(16, 16, 8),
                prompt_tokens=16)
FAST = TrainConfig(steps=4, batch=4, render_batch=2, warmup=2, render_size=8, stage1_fraction=0.5)
PROVENANCE_KEYS = {"checkpoint", "checkpoint_sha256", "variant", "seed", "code_commit", "model_config", "train_config",
                   "action_steps", "stage1_steps", "wall_time_s", "device", "eval_weights", "data", "final_losses",
                   "history"}


@pytest.fixture(scope="module")
def demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("synthetic")
    write_demo_file(root / "libero_object" / "alphabet_soup.hdf5", noise=0.1)
    return root


def _names(tr: Trainer) -> set[str]:
    return {n.split(".")[0] + "." + n.split(".")[1] for n, _ in tr.modules.named_parameters()}


def test_variants_build_what_the_paper_defines(demos: Path) -> None:
    g2 = TINY.grid ** 2
    tokens = {"base": 2 * g2 + TINY.prompt_tokens + 1, "z": 3 * g2 + TINY.prompt_tokens + 1,
              "blind": TINY.prompt_tokens + 1, "A": 3 * g2 + TINY.prompt_tokens + 1}
    for variant, n_tokens in tokens.items():
        cfg = replace(FAST, variant=variant)
        tr = Trainer(TINY, cfg, load_data(demos, TINY, cfg))
        names = _names(tr)
        assert ("policy.tge" in names) == (variant in ("z", "A")), variant  # Z: the queries and TGE
        assert ("decoder.inp" in names) == (variant == "A"), variant  # the Gaussian decoder: an objective only
        assert ("policy.encoder" in names) == (variant != "blind"), variant
        assert ("policy.image_proj" in names) == (variant != "blind"), variant
        b = tr.tensors(tr.data.batch(np.arange(2), TINY.chunk, TINY.history, TINY.horizons, np.random.default_rng(0),
                                     images=variant != "blind"), False)
        prefix, _, z = tr.net.encode(b["frames"], b["wrist"], b["state"], b["prompt"])
        assert prefix.shape[1] == n_tokens and (z is not None) == (variant in ("z", "A")), variant
    assert not VARIANTS["z"].switches.any and VARIANTS["z"].z and not VARIANTS["base"].z
    assert not VARIANTS["blind"].images


def test_every_variant_gets_the_same_action_steps_and_schedule(demos: Path, tmp_path: Path) -> None:
    """``steps`` action-loss steps for each; Stage I (2 of 4 here) comes on top for the objectives."""
    lrs = {}
    for variant in ("base", "z", "A", "full", "blind"):
        out = tmp_path / variant
        tr = train(demos, out, TINY, replace(FAST, variant=variant), checkpoint_every=100)
        meta = json.loads((out / "checkpoint.json").read_text())
        s1 = 2 if variant in ("A", "full") else 0
        assert (meta["action_steps"], meta["stage1_steps"], meta["step"], meta["total_steps"]) == (4, s1, 4 + s1, 4 + s1)
        assert sum("action" in h for h in meta["history"]) == 4 and sum("action" not in h for h in meta["history"]) == s1
        assert meta["eval_weights"] == "ema" and meta["device"] == "cpu" and meta["threads"] >= 1
        assert meta["wall_time_s"] > 0 and meta["data_load_s"] > 0
        lrs[variant] = [h["lr"] for h in tr.history if "action" in h]
    assert all(v == lrs["base"] for v in lrs.values()), lrs  # the action steps follow one schedule
    policy = NativeGaussianDream(str(tmp_path / "blind"))
    assert policy.requirements.cameras == ()  # nothing is rendered for the blind floor
    policy.reset(TaskInfo("libero_object", "alphabet_soup", INSTRUCTION, (), seed=1))
    assert policy.act({"state": np.zeros(8), "instruction": INSTRUCTION}).shape == (TINY.chunk, 7)


def test_resume_is_exact_across_stage_one(demos: Path, tmp_path: Path) -> None:
    cfg = replace(FAST, variant="full")  # 2 Stage I + 4 action steps
    straight = train(demos, tmp_path / "straight", TINY, cfg, checkpoint_every=100)
    tr = Trainer(TINY, cfg, load_data(demos, TINY, cfg))
    tr.train_step()  # stopped inside Stage I
    tr.save(tmp_path / "resumed")
    first_wall = json.loads((tmp_path / "resumed" / "checkpoint.json").read_text())["wall_time_s"]
    resumed = train(demos, tmp_path / "resumed", TINY, cfg, resume=True, checkpoint_every=100)
    assert resumed.step == straight.step == 6
    for (k, a), b in zip(straight.modules.state_dict().items(), resumed.modules.state_dict().values(), strict=True):
        assert torch.equal(a, b), k
    for k, v in straight.ema.items():
        assert torch.equal(v, resumed.ema[k]), k
    assert resumed.history == straight.history
    meta = json.loads((tmp_path / "resumed" / "checkpoint.json").read_text())
    assert meta["wall_time_s"] > first_wall and [s["from_step"] for s in meta["sessions"]] == [0, 1]


def test_row_a_reconstructs_the_frame_through_z(demos: Path) -> None:
    """Row A's colour term reads no frame (the appearance branch's frame input stays untrained) and
    moves the queries; with rendering (full) the frame skip is used, as in the paper."""
    for variant, frame_used in (("A", False), ("full", True)):
        cfg = replace(FAST, variant=variant)
        tr = Trainer(TINY, cfg, load_data(demos, TINY, cfg))
        assert tr.decoder is not None and tr.net.tge is not None
        rgb_in, queries = tr.decoder.rgb_in.weight.detach().clone(), tr.net.tge.queries.detach().clone()
        logs = tr.train_step()
        assert logs["stage"] == 1.0 and "render" in logs
        assert (not torch.equal(rgb_in, tr.decoder.rgb_in.weight)) == frame_used, variant
        assert not torch.equal(queries, tr.net.tge.queries), variant


def test_batched_loader_matches_the_per_sample_reference(demos: Path) -> None:
    import h5py

    mf = TINY.velocity_scale / TINY.horizons
    kw = {"horizons": TINY.horizons, "max_flow": mf}
    cached = DemoData(demos, 32, TINY.map_size, 8, True, **kw)
    plain = DemoData(demos, 32, TINY.map_size, 8, True, flow_cache_gb=0, **kw)
    assert cached.flow_cache is not None and plain.flow_cache is None
    rows = np.arange(len(cached))
    a = cached.batch(rows, TINY.chunk, TINY.history, TINY.horizons, np.random.default_rng(0), 0, True)
    b = plain.batch(rows, TINY.chunk, TINY.history, TINY.horizons, np.random.default_rng(0), 0, True)
    for k in a:
        assert np.array_equal(np.asarray(a[k]), np.asarray(b[k])), k  # the cache changes nothing
    with h5py.File(demos / "libero_object" / "alphabet_soup.hdf5") as f:
        actions = f["data/demo_1/actions"][()]
        executed = f["data/demo_1/executed_actions"][()]
        rgb = f["data/demo_1/obs/agentview_rgb"][()]
    assert not np.allclose(actions, executed)
    np.testing.assert_array_equal(cached.demos[1].actions, actions.astype(np.float32))  # the clean DART labels
    for row in (0, 7, len(cached.demos[0]), len(cached) - 2):
        i, t = cached.index[row]
        d = cached.demos[i]
        n = len(d)
        np.testing.assert_array_equal(a["frames"][row], d.agent[[max(t - o, 0) for o in TINY.history]])
        np.testing.assert_array_equal(a["actions"][row], d.actions[np.minimum(np.arange(t, t + TINY.chunk), n - 1)])
        for h in range(1, TINY.horizons + 1):
            assert a["horizon_ok"][row, h - 1] == (t + h <= n - 1)
            if t + h > n - 1:
                assert not a["flow_mask"][row, h - 1].any()
                continue
            f3d, ok = chained_scene_flow(d, int(t), h, cached.K_map, mf * h)  # type: ignore[arg-type]
            np.testing.assert_array_equal(a["flow_mask"][row, h - 1], ok)
            np.testing.assert_allclose(a["flow3d"][row, h - 1], f3d, rtol=1e-3, atol=1e-6)  # float16 centimetres
            assert ok.any()
    np.testing.assert_array_equal(cached.demos[1].agent, rgb)
    strided = DemoData(demos, 32, TINY.map_size, 8, False, frame_stride=5)
    assert [tuple(r) for r in strided.index] == [(i, t) for i in range(2) for t in range(0, 24, 5)]
    s = strided.batch(np.array([1]), TINY.chunk, TINY.history, TINY.horizons, np.random.default_rng(0))
    np.testing.assert_array_equal(s["frames"][0], cached.demos[0].agent[[0, 0, 5]])  # (5, 0): history at full rate
    shifted = cached.batch(rows[:3], TINY.chunk, TINY.history, TINY.horizons, np.random.default_rng(0), shift=3)
    assert shifted["frames"].shape == a["frames"][:3].shape and not np.array_equal(shifted["frames"], a["frames"][:3])


def test_provenance_follows_the_files(demos: Path, tmp_path: Path) -> None:
    data = tmp_path / "data"
    shutil.copytree(demos, data)
    f = data / "libero_object" / "alphabet_soup.hdf5"
    train(data, tmp_path / "full", TINY, replace(FAST, variant="full", steps=2), checkpoint_every=100,
          code_commit="abc123")
    train(data, tmp_path / "base", TINY, replace(FAST, variant="base", steps=2), checkpoint_every=100)
    p = provenance(tmp_path / "full")
    assert PROVENANCE_KEYS <= set(p)
    assert p["variant"] == "full" and p["seed"] == 0 and p["code_commit"] == "abc123"
    assert (p["action_steps"], p["stage1_steps"], p["eval_weights"]) == (2, 1, "ema")
    assert p["model_config"]["grid"] == 2 and p["train_config"]["steps"] == 2
    [rec] = p["data"]
    assert rec == {"file": str(f), "sha256": hashlib.sha256(f.read_bytes()).hexdigest(), "demos": 2,
                   "sidecars_sha256": hashlib.sha256(f.with_suffix(".sidecars.hdf5").read_bytes()).hexdigest(),
                   "recorded_by": "gdbench test", "action_noise": 0.1, "perturbations": []}
    assert provenance(tmp_path / "base")["data"][0]["sidecars_sha256"] is None  # no sidecars read
    assert [h["step"] for h in p["history"]] == [1.0, 2.0, 3.0] and {"loss", "lr", "gd"} <= set(p["history"][0])
    assert p["final_losses"]["action"] == pytest.approx(np.mean([h["action"] for h in p["history"][1:]]))
    weights = b"".join((tmp_path / "full" / n).read_bytes()
                       for n in ("model.safetensors", "ema.safetensors", "optimizer.safetensors"))
    assert p["checkpoint_sha256"] == hashlib.sha256(weights).hexdigest()

    write_demo_file(f, seed=1, noise=0.1, recorded_by=None)  # other demos, same sizes, from an older recorder
    train(data, tmp_path / "again", TINY, replace(FAST, variant="full", steps=2), checkpoint_every=100)
    q = provenance(tmp_path / "again")
    assert q["data"][0]["sha256"] != rec["sha256"] and q["data"][0]["sidecars_sha256"] != rec["sidecars_sha256"]
    assert q["data"][0]["recorded_by"] == "unknown (recorded before gdbench recorded it)"
    assert q["checkpoint_sha256"] != p["checkpoint_sha256"] and q["code_commit"] == "unknown"
    with pytest.raises(Exception, match="other demo files"):  # the same sample count, other files: not exact
        train(data, tmp_path / "full", TINY, replace(FAST, steps=2), resume=True)


def test_old_checkpoints_answer_unknown(demos: Path, tmp_path: Path) -> None:
    ckpt = tmp_path / "old"
    train(demos, ckpt, TINY, replace(FAST, variant="base", steps=2), checkpoint_every=100)
    meta = json.loads((ckpt / "checkpoint.json").read_text())
    for k in ("total_steps", "action_steps", "stage1_steps", "wall_time_s", "data_load_s", "device", "threads",
              "eval_weights", "code_commit", "sessions"):
        del meta[k]
    meta["data"] = [f"{demos / 'libero_object' / 'alphabet_soup.hdf5'} (2 demos)"]  # as checkpoints listed them
    (ckpt / "checkpoint.json").write_text(json.dumps(meta))
    p = provenance(ckpt)
    assert PROVENANCE_KEYS <= set(p)
    assert {p[k] for k in ("action_steps", "stage1_steps", "wall_time_s", "device", "eval_weights", "code_commit")} \
        == {"unknown"}
    assert p["data"][0]["demos"] == 2 and p["data"][0]["sha256"] == "unknown"
    assert NativeGaussianDream(str(ckpt)).variant == "base"  # still evaluates


def test_provenance_needs_no_torch(demos: Path, tmp_path: Path) -> None:
    train(demos, tmp_path / "ck", TINY, replace(FAST, variant="base", steps=1), checkpoint_every=100)
    code = ("import sys; sys.modules['torch'] = None\n"  # any torch import now fails
            "from gdbench.models.gaussiandream.provenance import provenance\n"
            f"p = provenance({str(tmp_path / 'ck')!r}); print(p['variant'], p['action_steps'])")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert r.returncode == 0 and r.stdout.split() == ["base", "1"], r.stderr


def test_device_check() -> None:
    from click.testing import CliRunner

    from gdbench.cli import cli

    assert check_device("cpu") == "cpu" and check_device(" CPU ") == "cpu"
    with pytest.raises(click.BadParameter, match="'gpu' is not a device .*available here: cpu"):
        check_device("gpu")
    if not torch.cuda.is_available():
        with pytest.raises(click.BadParameter, match="'cuda:1' is not available here; available here: cpu"):
            check_device("cuda:1")
        r = CliRunner().invoke(cli, ["train", "--data", ".", "--out", "x", "--device", "cuda"])
        assert r.exit_code == 2 and "'cuda' is not available here" in r.output


@dataclasses.dataclass(frozen=True)
class _Variant:  # report.ablation.Variant with its training variant
    name: str
    policy: str = "gaussiandream"
    args: dict = dataclasses.field(default_factory=dict)
    on: tuple[str, ...] = ()
    seed: int = 0
    perturb: tuple[str, ...] = ()
    train: str = ""


def test_ablation_variant_picks_its_training_variant(demos: Path, tmp_path: Path) -> None:
    fast = {"batch": 4, "render_batch": 2, "warmup": 2, "render_size": 8}
    for v, seed, variant, path in (
            (_Variant("base"), None, "base", "base"),  # no switches: the true base, not a full model with all off
            (_Variant("floor", train="blind"), 3, "blind", "floor/seed-3"),
            (_Variant("A", on=("Current Reconstruction",), seed=5), None, "A", "A"),
            (_Variant("cur+fut", on=("Current Reconstruction", "Future Prediction")), 1, "custom", "cur+fut/seed-1")):
        out = train_ablation_variant("tiny", v, demos, tmp_path, 2, 1, TINY, seed=seed,
                                     train_overrides={**fast, "frame_stride": 2})
        ckpt = tmp_path / "checkpoints" / "tiny" / path
        assert out.args == {"checkpoint": str(ckpt)} and out.policy == "gaussiandream-native"
        meta = json.loads((ckpt / "checkpoint.json").read_text())
        assert meta["train"]["variant"] == variant and meta["action_steps"] == 2
        assert meta["train"]["seed"] == (seed if seed is not None else v.seed) and meta["train"]["frame_stride"] == 2
    assert meta["train"]["switches"] == {"current": True, "future": True, "render": False, "depth": False}
    base = tmp_path / "checkpoints" / "tiny" / "base" / "checkpoint.json"
    saved = base.read_text()
    train_ablation_variant("tiny", _Variant("base"), demos, tmp_path, 2, 1, TINY,
                           train_overrides={**fast, "frame_stride": 2})
    assert base.read_text() == saved  # finished with the same recipe: reused, not retrained
    with pytest.raises(Exception, match="frame_stride=2, this ablation asks for frame_stride=1"):
        train_ablation_variant("tiny", _Variant("base"), demos, tmp_path, 2, 1, TINY, train_overrides=fast)
    with pytest.raises(Exception, match="train = 'E' is not a training variant"):
        train_ablation_variant("tiny", _Variant("e", train="E"), demos, tmp_path, 2, 1, TINY)
