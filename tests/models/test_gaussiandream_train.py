"""Training the native GaussianDream on a real recorded demo: the inputs it trains on are the
pixels the episode runner hands it at inference, the objective's terms, overfitting one demo,
exact resume, the checkpoint round trip with golden outputs, the policy adapter (no decoder at
inference) inside `gdbench run`, and the CLI's errors."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from gdbench.families import load_suite
from gdbench.models.gaussiandream.config import GDConfig
from gdbench.models.gaussiandream.data import Demo, DemoData, chained_scene_flow
from gdbench.models.gaussiandream.provenance import provenance
from gdbench.models.gaussiandream.train import TrainConfig, Trainer, load_data, train
from gdbench.paths import REPO_DIR
from gdbench.policies.base import Requirements, TaskInfo
from gdbench.policies.native import NativeGaussianDream

SUITE, TASK_NAME = "libero_object", "alphabet_soup"
TASK = load_suite(SUITE).task(TASK_NAME)
TINY = GDConfig(image_size=32, grid=2, temporal_width=32, prefix_width=32, layers=1, heads=2,
                encoder_channels=(8, 16, 16), expert_width=32, expert_layers=1, decoder_channels=(16, 16, 8),
                prompt_tokens=16)
FAST = TrainConfig(steps=8, batch=4, render_batch=2, warmup=2, render_size=8, stage1_fraction=0.25)


def _cli(*args: str, cwd: Path = REPO_DIR) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "gdbench.cli", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=600, check=False)


@pytest.fixture(scope="module")
def demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One demo recorded and given sidecars by the commands, in their own processes (as users do;
    the evaluation then renders in another process)."""
    root = tmp_path_factory.mktemp("demos")
    for args in (("demos", "--suite", SUITE, "--task", TASK_NAME, "--episodes", "1", "--image-size", "32", "--out",
                  str(root)), ("sidecars", str(root))):
        p = _cli(*args)
        assert p.returncode == 0, p.stderr
    return root


def test_training_inputs_are_the_inference_observations(demos: Path) -> None:
    """Replaying the demo through the episode runner, the observation at each query is the demo
    sample the trainer builds for that step (same pixels, history padding, state)."""
    import h5py

    from gdbench.protocol.episode import run_episode
    from gdbench.sim.env import GdbenchEnv

    data = DemoData(demos, 32, TINY.map_size, 8, with_targets=False)
    demo = data.demos[0]
    with h5py.File(demos / SUITE / f"{TASK_NAME}.hdf5") as f:
        seed = int(f["data/demo_0"].attrs["seed"])
        actions = f["data/demo_0/actions"][()]  # float64, as executed (the trainer's copy is float32)
    seen: list[tuple[int, dict[str, Any]]] = []

    class Replay:
        requirements = Requirements(cameras=("agentview", "robot0_eye_in_hand"), image_size=32,
                                    history=TINY.history, convention="gdbench", replan_every=5)

        def __init__(self) -> None:
            self.t = 0

        def reset(self, task: TaskInfo) -> None:
            self.t = 0

        def act(self, obs: dict[str, Any]) -> np.ndarray:
            seen.append((self.t, obs))
            chunk = actions[self.t:self.t + 5]
            self.t += len(chunk)
            return chunk

        def close(self) -> None:
            pass

    env = GdbenchEnv(TASK, cameras=(), image_size=32, privileged=True)
    try:
        env.init_states = env.sample_state(np.random.default_rng(seed))[None]
        result = run_episode(env, Replay(), TASK, 0, "replay", scene_seed=seed)
    finally:
        env.close()
    assert result.success and result.error is None
    assert len(seen) >= 3
    rng = np.random.default_rng(0)
    for t, obs in seen:
        s = data.sample(demo, t, TINY.chunk, TINY.history, TINY.horizons, rng)
        np.testing.assert_array_equal(obs["agentview_image"], s["frames"])  # (t-10, t-5, t), raw orientation
        np.testing.assert_array_equal(obs["robot0_eye_in_hand_image"][-1], s["wrist"])
        np.testing.assert_allclose(obs["state"], s["state"], atol=1e-5)  # stored as float32
        assert obs["instruction"] == s["prompt"]


def test_demos_recorded_larger_are_resized_alike_in_training_and_inference(demos: Path, tmp_path: Path) -> None:
    """A model smaller than the demos' frames (an official suite's 256 px into a 96 px model): the loader
    resizes the frames once, the checkpoint records their size, the policy asks the suite for that size
    and resizes what it gets the same way, so its input is the training input, pixel for pixel."""
    small = replace(TINY, image_size=16)
    train(demos, tmp_path / "ck", small, replace(FAST, steps=2, stage1_fraction=0.0))
    assert json.loads((tmp_path / "ck" / "checkpoint.json").read_text())["input_size"] == 32
    policy = NativeGaussianDream(str(tmp_path / "ck"))
    assert policy.requirements.image_size == 32  # the suite renders what the demos held
    big, little = (DemoData(demos, size, TINY.map_size, 8, with_targets=False) for size in (32, 16))
    rng = np.random.default_rng(0)
    for t in (0, 7, 20):
        s32 = big.sample(big.demos[0], t, TINY.chunk, TINY.history, TINY.horizons, rng)
        s16 = little.sample(little.demos[0], t, TINY.chunk, TINY.history, TINY.horizons, rng)
        assert s16["frames"].shape[1:] == (16, 16, 3)
        obs = {"agentview_image": s32["frames"], "robot0_eye_in_hand_image": s32["wrist"], "state": s32["state"],
               "instruction": s32["prompt"]}
        frames, wrist, _, _ = policy._inputs([obs])
        expect = torch.from_numpy(np.ascontiguousarray(s16["frames"])).movedim(-1, -3).float() / 255.0
        assert torch.equal(frames[0], expect)
        assert torch.equal(wrist[0], torch.from_numpy(np.ascontiguousarray(s16["wrist"])).movedim(-1, -3).float() / 255.0)
    with pytest.raises(ValueError, match="expected the agent view as 3 frames of 32 px"):
        policy._inputs([{**obs, "agentview_image": s16["frames"]}])  # frames of another size are refused
    with pytest.raises(Exception, match="resized down from the demos' frames, never up"):
        DemoData(demos, 48, TINY.map_size, 8, with_targets=False)


def test_chained_scene_flow_on_a_known_motion() -> None:
    """A plane at 1 m moving 1 pixel right per step: the 3-step flow is 3 pixels of motion at 1 m."""
    m, t = 16, 5
    K = np.array([[20.0, 0, 7.5], [0, 20.0, 7.5], [0, 0, 1]])
    flow = np.zeros((t - 1, m, m, 2), np.float16)
    flow[..., 0] = 1.0
    d = Demo("x", "x", np.zeros((t, 32, 32, 3), np.uint8), np.zeros((t, 32, 32, 3), np.uint8),
             np.zeros((t, 8), np.float32), np.zeros((t, 7), np.float32),
             depth_m=np.ones((t, m, m), np.float16), flow_m=flow, mask_m=np.ones((t - 1, m, m), bool))
    f3d, ok = chained_scene_flow(d, 0, 3, K)
    assert ok[:, : m - 3].all() and not ok[:, m - 3:].any()  # flowed out of the image on the right
    np.testing.assert_allclose(f3d[ok], np.tile([3 / 20.0, 0, 0], (int(ok.sum()), 1)), atol=1e-6)
    _, ok_bounded = chained_scene_flow(d, 0, 3, K, max_flow=0.1)  # beyond the head's range: masked
    assert not ok_bounded.any()


def test_objective_terms_follow_the_switches(demos: Path) -> None:
    for variant, terms in (("full", {"render", "depth", "flow", "render_future", "depth_future"}),
                           ("A", {"render"}), ("C", {"render", "depth", "flow"}),
                           ("D", {"render", "flow", "render_future"})):
        cfg = replace(FAST, variant=variant, stage1_fraction=0.5)
        tr = Trainer(TINY, cfg, load_data(demos, TINY, cfg))
        logs = tr.train_step()
        assert set(logs) & {"render", "depth", "flow", "render_future", "depth_future"} == terms, variant
        assert "action" not in logs and logs["stage"] == 1.0  # Stage I: the Gaussian objective alone
        assert np.isfinite(logs["loss"])
    base = Trainer(TINY, replace(FAST, variant="base"), load_data(demos, TINY, replace(FAST, variant="base")))
    assert base.decoder is None and base.net.tge is None
    logs = base.train_step()
    assert "action" in logs and "gd" not in logs  # no Stage I, no Gaussian objective


def test_overfits_one_demo(demos: Path) -> None:
    """The action loss on the demo's steps (every 4th, the set it trains on) falls by 10x."""
    cfg = replace(FAST, variant="base", steps=250, batch=24, warmup=10, lr=3e-3, shift=0, ema=0.0, frame_stride=4)
    tr = Trainer(TINY, cfg, load_data(demos, TINY, cfg))
    rows = np.arange(len(tr.data))

    b = tr.tensors(tr.data.batch(rows, TINY.chunk, TINY.history, TINY.horizons, np.random.default_rng(0)), False)

    def losses() -> tuple[float, float]:
        """(flow-matching loss on fixed noise and times, error of the sampled chunks)"""
        with torch.no_grad():
            prefix, mask, _ = tr.net.encode(b["frames"], b["wrist"], b["state"], b["prompt"])
            fm = np.mean([float(tr.net.action_loss(b["actions"], prefix, mask, torch.Generator().manual_seed(i)))
                          for i in range(4)])
            sampled = tr.net.sample(prefix, mask, torch.Generator().manual_seed(9))
        return float(fm), float(((sampled - b["actions"]) ** 2).mean())

    fm0, err0 = losses()
    for _ in range(cfg.steps):
        tr.train_step()
    fm1, err1 = losses()
    assert fm1 < fm0 / 4, (fm0, fm1)
    assert err1 < err0 / 10, (err0, err1)


def test_every_variant_trains_on_a_real_demo(demos: Path, tmp_path: Path) -> None:
    """base (no Z, no decoder), z (Z, no decoder), blind (no encoder), A and full: the same action
    steps each, Stage I on top for the objectives, finite losses, the recorded budget."""
    from safetensors import safe_open

    for variant, prefixes in (("base", {"policy.encoder"}), ("z", {"policy.encoder", "policy.tge"}),
                              ("blind", set()), ("A", {"policy.encoder", "policy.tge", "decoder."}),
                              ("full", {"policy.encoder", "policy.tge", "decoder."})):
        tr = train(demos, tmp_path / variant, TINY, replace(FAST, variant=variant, steps=4), checkpoint_every=100)
        assert all(np.isfinite(h["loss"]) for h in tr.history)
        with safe_open(str(tmp_path / variant / "model.safetensors"), framework="pt") as sf:
            keys = list(sf.keys())
        for p in ("policy.encoder", "policy.tge", "decoder."):
            assert any(k.startswith(p) for k in keys) == (p in prefixes), (variant, p)
        meta = json.loads((tmp_path / variant / "checkpoint.json").read_text())
        assert meta["action_steps"] == 4 and meta["stage1_steps"] == (1 if "decoder." in prefixes else 0)


def test_resume_is_exact_and_the_checkpoint_round_trips(demos: Path, tmp_path: Path) -> None:
    straight = train(demos, tmp_path / "straight", TINY, FAST, checkpoint_every=100)
    # an interrupted run: stop after 3 steps (the checkpoint written then), resume to the end
    cfg = FAST
    tr = Trainer(TINY, cfg, load_data(demos, TINY, cfg))
    for _ in range(3):
        tr.train_step()
    tr.save(tmp_path / "resumed")
    resumed = train(demos, tmp_path / "resumed", TINY, FAST, resume=True, checkpoint_every=100)
    assert resumed.step == straight.step == FAST.total_steps == FAST.steps + 2  # Stage I on top
    for (k, a), b in zip(straight.modules.state_dict().items(), resumed.modules.state_dict().values(), strict=True):
        assert torch.equal(a, b), k
    for k, v in straight.ema.items():
        assert torch.equal(v, resumed.ema[k]), k
    with pytest.raises(Exception, match="already holds a checkpoint"):
        train(demos, tmp_path / "straight", TINY, FAST)
    # a save interrupted between its files is detected, not resumed from mixed steps
    import shutil

    mixed = tmp_path / "mixed"
    shutil.copytree(tmp_path / "resumed", mixed)
    tr.save(tmp_path / "early")  # step 3
    shutil.copy(tmp_path / "early" / "ema.safetensors", mixed / "ema.safetensors")
    with pytest.raises(Exception, match="ema.safetensors is from step 3, checkpoint.json from step 10"):
        train(demos, mixed, TINY, FAST, resume=True)

    # golden outputs: the EMA network's actions, computed in memory, equal the loaded policy's
    ckpt = tmp_path / "straight"
    from safetensors import safe_open

    with safe_open(str(ckpt / "model.safetensors"), framework="pt") as sf:
        assert any(k.startswith("decoder.") for k in sf.keys())  # noqa: SIM118  (a decoder was trained...)
    policy = NativeGaussianDream(str(ckpt), seed=0)
    n_inference = sum(p.numel() for p in policy.net.parameters())
    assert n_inference == sum(p.numel() for p in straight.net.parameters())  # ...and is not built at inference
    assert not any("decoder" in name for name, _ in policy.net.named_modules())
    rng = np.random.default_rng(1)
    obs = {"agentview_image": rng.integers(0, 255, (3, 32, 32, 3), dtype=np.uint8),
           "robot0_eye_in_hand_image": rng.integers(0, 255, (3, 32, 32, 3), dtype=np.uint8),
           "state": rng.normal(size=8), "instruction": TASK.instruction}
    task = TaskInfo(SUITE, TASK_NAME, TASK.instruction, (), seed=7)
    policy.reset(task)
    got = policy.act(obs)
    policy.reset(task)
    np.testing.assert_array_equal(policy.act(obs), got)  # the episode seed fixes the noise
    net = straight.net
    net.load_state_dict(straight.ema)
    net.eval()
    with torch.no_grad():
        frames, wrist, state, prompt = policy._inputs([obs])
        prefix, mask, _ = net.encode(frames, wrist, state, prompt)
        noise = torch.randn((TINY.chunk, TINY.action_dim), generator=torch.Generator().manual_seed(7))[None]
        a = net.sample(prefix, mask, noise=noise)[0].double().numpy()
    golden = np.clip(a * policy.a_std + policy.a_mean, -1, 1)
    np.testing.assert_allclose(got, golden, rtol=0, atol=1e-12)
    assert got.shape == (TINY.chunk, 7)
    batched = policy.act_batch([obs, obs], [task, task], [policy.batch_state(task), policy.batch_state(task)])
    np.testing.assert_allclose(batched[0], got, atol=1e-5)


def test_train_and_run_from_the_command_line(demos: Path, tmp_path: Path) -> None:
    ckpt = tmp_path / "ck"
    tiny = [x for k, v in TINY.to_dict().items() if k != "extra" and v != getattr(GDConfig(), k)
            for x in ("--set", f"{k}={json.dumps(v)}")]
    base = ("train", "--data", str(demos), "--variant", "base", "--steps", "4", "--batch", "4", *tiny)
    p = _cli(*base, "--out", str(ckpt))
    assert p.returncode == 0, p.stderr
    assert "variant base, step 4" in p.stdout
    meta = json.loads((ckpt / "checkpoint.json").read_text())
    assert meta["step"] == 4 and meta["train"]["variant"] == "base" and len(meta["history"]) == 4
    assert GDConfig.from_dict(meta["model"]) == replace(TINY, use_prefix=False)
    # the demos are 32 px, the small preset reads 96 px: a clear error, exit 2
    p = _cli("train", "--data", str(demos), "--steps", "4", "--out", str(tmp_path / "ck96"))
    assert p.returncode == 2 and "record demos with --image-size 96" in p.stderr, p.stderr
    if not torch.cuda.is_available():
        p = _cli(*base, "--device", "cuda", "--out", str(tmp_path / "gpu"))
        assert p.returncode == 2 and "'cuda' is not available here" in p.stderr, p.stderr
    p = _cli("train", "--data", str(demos), "--set", "grdi=4", "--out", str(tmp_path / "x"))
    assert p.returncode == 2 and "unknown model field 'grdi'" in p.stderr, p.stderr
    p = _cli("train", "--data", str(demos), "--variant", "E", "--steps", "4", "--out", str(tmp_path / "x"))
    assert p.returncode == 2 and "valid: full, A, B, C, D, base" in p.stderr
    p = _cli(*base, "--out", str(ckpt))
    assert p.returncode == 2 and "pass --resume" in p.stderr
    # the checkpoint evaluated by gdbench run, through the card
    out = tmp_path / "results"
    p = _cli("run", "--suite", SUITE, "--task", TASK_NAME, "--trials", "1", "--workers", "1", "--policy",
             "gaussiandream-native", "--policy-arg", f"checkpoint={json.dumps(str(ckpt))}", "--out", str(out))
    assert p.returncode == 0, p.stderr
    [run] = list((out / "runs").iterdir())
    [ep] = [json.loads(line) for line in (run / "episodes.jsonl").read_text().splitlines()]
    assert ep["error"] is None and ep["policy_calls"] > 0
    cfg = json.loads((run / "run.json").read_text())["config"]
    assert cfg["observation"]["convention"]["name"] == "gdbench"


def test_missing_sidecars_is_a_clear_error(tmp_path: Path, demos: Path) -> None:
    import shutil

    shutil.copy(demos / SUITE / f"{TASK_NAME}.hdf5", tmp_path / f"{TASK_NAME}.hdf5")
    with pytest.raises(Exception, match="no sidecars"):
        load_data(tmp_path, TINY, FAST)
    load_data(tmp_path, TINY, replace(FAST, variant="base"))  # the base policy needs none


def test_ablate_trains_each_variant_and_writes_the_grid(demos: Path, tmp_path: Path) -> None:
    spec = tmp_path / "tiny.toml"
    spec.write_text('''[ablation]
name = "tiny"
suites = ["libero_object"]
switches = ["Current Reconstruction", "Future Prediction", "Rendering Branch", "Depth Branch"]
tasks = ["alphabet_soup"]
trials = 1

[[variants]]
name = "base"
policy = "gaussiandream"
on = []

[[variants]]
name = "A"
policy = "gaussiandream"
on = ["Current Reconstruction"]

[[variants]]
name = "full"
policy = "gaussiandream"
on = ["Current Reconstruction", "Future Prediction", "Rendering Branch", "Depth Branch"]
''')
    tiny = [x for k, v in TINY.to_dict().items() if k != "extra" and v != getattr(GDConfig(), k)
            for x in ("--set", f"{k}={json.dumps(v)}")]
    out = tmp_path / "results"
    args = ("ablate", "--spec", str(spec), "--train", "--data", str(demos), "--steps", "3", "--workers", "1",
            "--out", str(out), *tiny)
    p = _cli(*args)
    assert p.returncode == 0, p.stderr
    for v, on in (("base", set()), ("A", {"current"}), ("full", {"current", "future", "render", "depth"})):
        meta = json.loads((out / "checkpoints" / "tiny" / v / "checkpoint.json").read_text())
        assert meta["action_steps"] == 3 and {k for k, x in meta["train"]["switches"].items() if x} == on
        assert meta["train"]["variant"] == v  # no switches: the true base (no Z), not a full model with all off
        assert (meta["model"]["use_prefix"], meta["code_commit"] != "unknown") == (v != "base", True)
        run = json.loads((out / "runs" / f"ablate-tiny-{v}-libero_object" / "run.json").read_text())
        assert run["config"]["policy_adapter"] == "gaussiandream_native"
        assert run["config"]["policy_params"]["checkpoint"] == str(out / "checkpoints" / "tiny" / v)
        prov = provenance(out / "checkpoints" / "tiny" / v)  # recorded by gdbench run, history left out
        assert run["provenance"]["checkpoint_sha256"] == prov["checkpoint_sha256"] and "history" not in run["provenance"]
    grid = (out / "ablations" / "tiny" / "grid.md").read_text()
    assert "|  | base | A | full |" in grid and "| Future Prediction | ✗ | ✗ | ✓ |" in grid
    p = _cli(*args[:7], "5", *args[8:])  # other steps than the checkpoints': refused, not retrained
    assert p.returncode == 2 and "trained for 3 steps, not 5" in p.stderr, p.stderr
