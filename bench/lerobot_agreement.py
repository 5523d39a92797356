"""One LeRobot checkpoint scored by gdbench and by lerobot-eval's own LIBERO env: do they agree?

The proof that gdbench's number for a policy is the number the field's own harness gives. Each step is
skipped when its output exists, so an interrupted run resumes:

1. ``gdbench demos`` records the scripted expert on one official LIBERO-Object task, on new init states
   drawn by the benchmark's own placement (never one of the 50 it ships);
2. ``gdbench export-lerobot`` writes them as a LeRobot v3.0 dataset (LeRobot's LIBERO features);
3. ``lerobot-train`` (LeRobot's own training, offline: ``--dataset.root``, no hub) trains a Diffusion
   Policy (or an ACT) on it;
4. the checkpoint is evaluated on the task's official init states through gdbench
   (``gdbench run --policy lerobot``: openpi's protocol, MuJoCo 2.3.7, robosuite 1.4) and through
   ``lerobot-eval --env.type=libero`` (LeRobot's own LIBERO env: hf-libero on MuJoCo 3.3.0, made by
   ``make lerobot-libero``), trial ``i`` being init state ``i`` in both;
5. both rates are printed with Wilson 95% intervals, with the per-trial agreement and the exact
   McNemar test on the discordant trials.

Known differences between the harnesses, which the test decides whether they matter: MuJoCo 2.3.7
against 3.3.0 (the contacts differ in the last digits, so trials are statistically, not bitwise,
alike); LeRobot computes the state's axis-angle in float32 (openpi in float64); LeRobot seeds each
episode's env (openpi seeds once with 7: fixture placement draws); both settle 10 no-op steps and
give LIBERO-Object 280 steps.

    .venv/bin/python bench/lerobot_agreement.py --work /tmp/agree [--demos 50 --steps 3000 --trials 50]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SUITE = "official_libero_object"
LEROBOT_SUITE = "libero_object"


# lerobot-train's policy options. ACT at LeRobot's defaults took 20 s a batch-8 step here under load (ResNet-18 on
# two 256 px views); this Diffusion Policy resizes inside the model (96 px): 0.93 s a batch-16 step on an idle
# machine. It runs as a queue policy (one observation step, 8 of 16 actions executed): gdbench renders per chunk
POLICIES = {
    "act": ["--policy.type=act"],
    "diffusion": ["--policy.type=diffusion", "--policy.use_group_norm=true", "--policy.resize_shape=[96,96]",
                  "--policy.n_obs_steps=1", "--policy.horizon=16", "--policy.n_action_steps=8",
                  "--policy.drop_n_last_frames=8", "--policy.down_dims=[64,128,256]",
                  "--policy.noise_scheduler_type=DDIM", "--policy.num_inference_steps=10",
                  # a CPU budget of a few thousand steps: a shorter warm-up and a larger rate than the defaults
                  "--policy.optimizer_lr=3e-4", "--policy.scheduler_warmup_steps=100"],
}


def sh(cmd: list[str], env: dict[str, str] | None = None, log: Path | None = None) -> float:
    print("+", " ".join(cmd), flush=True)
    t0 = time.perf_counter()
    with open(log, "w") if log else open(os.devnull, "w") as out:
        done = subprocess.run(cmd, env=env, stdout=out if log else None, stderr=subprocess.STDOUT if log else None,
                              check=False)
    if done.returncode != 0:
        raise SystemExit(f"failed ({done.returncode}): {' '.join(cmd)}" + (f"; see {log}" if log else ""))
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, required=True)
    ap.add_argument("--task", default="pick_up_the_alphabet_soup_and_place_it_in_the_basket")
    ap.add_argument("--demos", type=int, default=50)
    ap.add_argument("--steps", type=int, default=3000, help="lerobot-train steps")
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--policy", choices=list(POLICIES), default="diffusion")
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--save-freq", type=int, default=0, help="lerobot-train checkpoints every N steps (0: at the end)")
    ap.add_argument("--checkpoint", default="", help="score this checkpoint folder instead of training one")
    args = ap.parse_args()
    work = args.work.resolve()
    work.mkdir(parents=True, exist_ok=True)
    bin_ = REPO / ".venv" / "bin"
    lerobot_bin = REPO / ".venv-lerobot" / "bin"
    gl = {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "osmesa"), "PYOPENGL_PLATFORM": "osmesa"}
    sys.path.insert(0, str(REPO))
    from gdbench.policies.lerobot import child_env

    lenv = {**child_env(), **gl, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "2")}
    ckpt_given = Path(args.checkpoint).resolve() if args.checkpoint else None
    timings: dict[str, float] = {}

    demos = work / "demos" / SUITE / f"{args.task}.hdf5"
    if not (work / "demos.done").exists() and ckpt_given is None:
        timings["demos"] = sh([str(bin_ / "gdbench"), "demos", "--suite", SUITE, "--task", args.task, "--episodes",
                               str(args.demos), "--out", str(work / "demos")], {**os.environ, **gl}, work / "demos.log")
        (work / "demos.done").touch()
    dataset = work / "dataset"
    if not dataset.exists() and ckpt_given is None:
        timings["export"] = sh([str(bin_ / "gdbench"), "export-lerobot", str(demos), "--out", str(dataset)],
                               {**os.environ, **gl})
    train = work / "train"
    ckpt = ckpt_given or train / "checkpoints" / "last" / "pretrained_model"
    if not ckpt.exists():
        timings["train"] = sh([str(lerobot_bin / "lerobot-train"), f"--dataset.repo_id=gdbench/{SUITE}",
                               f"--dataset.root={dataset}", "--dataset.video_backend=pyav", *POLICIES[args.policy],
                               "--policy.device=cpu", "--policy.push_to_hub=false",
                               "--policy.pretrained_backbone_weights=null", f"--steps={args.steps}",
                               f"--batch_size={args.batch}", f"--save_freq={args.save_freq or args.steps}",
                               "--log_freq=100", "--num_workers=2", "--wandb.enable=false", f"--seed={args.seed}",
                               f"--output_dir={train}"], lenv, work / "train.log")

    import gdbench
    from gdbench.families import load_suite
    from gdbench.report.stats import mcnemar_exact, wilson_interval

    task_id = load_suite(SUITE).task_names.index(args.task)
    le_dir = work / "lerobot_eval"
    le_proc = None
    if not (le_dir / "eval_info.json").exists():  # LeRobot's side runs beside gdbench's, on the other core
        cfg = REPO / ".lerobot-libero"
        if not (cfg / ".gdbench-ready").exists():
            raise SystemExit("LeRobot's LIBERO env is not installed: run `make lerobot-libero`")
        env = {**lenv, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(cfg / "site"), "LIBERO_CONFIG_PATH": str(cfg / "config")}
        cmd = [str(lerobot_bin / "lerobot-eval"), "--env.type=libero", f"--env.task={LEROBOT_SUITE}",
               f"--env.task_ids=[{task_id}]", "--env.observation_height=256", "--env.observation_width=256",
               f"--policy.path={ckpt}", "--policy.device=cpu", f"--eval.n_episodes={args.trials}",
               "--eval.batch_size=1", f"--output_dir={le_dir}"]
        print("+", " ".join(cmd), flush=True)
        le_log = open(work / "lerobot_eval.log", "w")  # noqa: SIM115 - closed after the process
        le_proc = (subprocess.Popen(cmd, env=env, stdout=le_log, stderr=subprocess.STDOUT), time.perf_counter())
    gd_file = work / "gdbench.json"
    if not gd_file.exists():
        t0 = time.perf_counter()
        run = gdbench.evaluate(SUITE, "lerobot", policy_args={"path": str(ckpt)}, tasks=[args.task],
                               trials=args.trials, workers=1, out=work / "results")
        timings["gdbench"] = time.perf_counter() - t0
        gd_file.write_text(json.dumps({str(r.trial): r.success for r in run.records}))
    ours = {int(k): v for k, v in json.loads(gd_file.read_text()).items()}
    if le_proc is not None:
        code = le_proc[0].wait()
        timings["lerobot-eval"] = time.perf_counter() - le_proc[1]
        if code != 0:
            raise SystemExit(f"lerobot-eval failed ({code}); see {work / 'lerobot_eval.log'}")
    info = json.loads((le_dir / "eval_info.json").read_text())
    theirs = dict(enumerate(bool(s) for s in info["per_task"][0]["metrics"]["successes"]))
    trials = sorted(set(ours) & set(theirs))
    n = len(trials)
    k_ours, k_theirs = sum(ours[t] for t in trials), sum(theirs[t] for t in trials)
    b = sum(ours[t] and not theirs[t] for t in trials)
    c = sum(theirs[t] and not ours[t] for t in trials)

    def row(name: str, k: int) -> str:
        lo, hi = wilson_interval(k, n)
        return f"{name:34} {100 * k / n:5.1f}%  ({k}/{n})  95% CI [{100 * lo:.1f}, {100 * hi:.1f}]"

    kind = json.loads((ckpt / "config.json").read_text()).get("type", "?")
    trained = (f"{args.steps} steps x batch {args.batch} on {args.demos} expert demos" if ckpt_given is None
               else f"the given checkpoint {ckpt}")
    print(f"\n{kind} ({trained}) on {SUITE}/{args.task}, init states 0..{n - 1}")
    print(row("gdbench (openpi's protocol)", k_ours))
    print(row("lerobot-eval (LeRobot's LIBERO env)", k_theirs))
    print(f"per-trial agreement {n - b - c}/{n}; discordant: {b} gdbench only, {c} lerobot-eval only; "
          f"exact McNemar p = {mcnemar_exact(b, c):.3f}")
    if timings:
        print("seconds:", {k: round(v) for k, v in timings.items()})


if __name__ == "__main__":
    main()
