"""One LeRobot checkpoint scored by gdbench and by lerobot-eval's own env: do they agree?

The proof that gdbench's number for a policy is the number the field's own harness gives. Each step is
skipped when its output exists, so an interrupted run resumes:

1. ``gdbench demos`` records expert demos: ``--benchmark libero`` (default) gdbench's scripted expert on one
   official LIBERO-Object task, on new init states drawn by the benchmark's own placement (never one of the 50
   it ships); ``--benchmark metaworld`` the metaworld package's scripted policies on every MT10 task, on
   configurations drawn by the package's task sampling (never a frozen trial), seen as LeRobot's Meta-World
   env shows them (corner2 at 480 px);
2. ``gdbench export-lerobot`` writes them as a LeRobot v3.0 dataset (LeRobot's LIBERO or Meta-World features);
3. ``lerobot-train`` (LeRobot's own training, offline: ``--dataset.root``, no hub) trains a Diffusion
   Policy (or an ACT) on it;
4. the checkpoint is evaluated through gdbench (``gdbench.evaluate(..., "lerobot")``) and through
   ``lerobot-eval`` with LeRobot's own env: LIBERO (``--env.type=libero``: hf-libero on MuJoCo 3.3.0, made by
   ``make lerobot-libero``) on the task's official init states, trial ``i`` being init state ``i`` in both;
   Meta-World (``--env.type=metaworld``: metaworld 3.0.0, LeRobot's seeds 1000, 1001, ...) on scenes of its
   own drawing, since LeRobot's env does not fix them;
5. both rates are printed with Wilson 95% intervals; paired trials (LIBERO) with the per-trial agreement and
   the exact McNemar test on the discordant trials, unpaired ones (Meta-World) with Fisher's exact test, per
   task and pooled.

Known differences between the harnesses, which the test decides whether they matter: LIBERO: MuJoCo 2.3.7
against 3.3.0 (the contacts differ in the last digits, so trials are statistically, not bitwise, alike);
LeRobot computes the state's axis-angle in float32 (openpi in float64); LeRobot seeds each episode's env
(openpi seeds once with 7: fixture placement draws); both settle 10 no-op steps and give LIBERO-Object 280
steps. Meta-World: metaworld 3.1.1 against 3.0.0; gdbench's frozen scenes against LeRobot's seeded draws;
both stop an episode at its first success and give it 500 steps.

    .venv/bin/python bench/lerobot_agreement.py --work /tmp/agree [--demos 50 --steps 3000 --trials 50]
    .venv/bin/python bench/lerobot_agreement.py --benchmark metaworld --work /tmp/agree_mw --demos 20 --trials 10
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
# benchmark -> (gdbench suite, `gdbench demos` options, LeRobot's env and suite)
BENCHMARKS = {
    "libero": {"suite": "official_libero_object", "demo_args": [], "lerobot_suite": "libero_object",
               "task": "pick_up_the_alphabet_soup_and_place_it_in_the_basket"},
    # LeRobot's Meta-World env renders corner2 at 480 px: the demos, and so the checkpoint, see that
    "metaworld": {"suite": "metaworld_mt10", "demo_args": ["--image-size", "480"], "lerobot_suite": "",
                  "task": ""},
}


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


# lerobot-eval as its console script runs it, except that it writes no videos: it renders up to 10 episodes a task
# at 640 x 480 for them, every step (about half of a Meta-World step's time here); those renders read the scene
# and never change it, so the rollouts and their successes are lerobot-eval's own
NO_VIDEOS = """
import functools, sys
import lerobot.scripts.lerobot_eval as le
le.eval_policy_all = functools.partial(le.eval_policy_all, max_episodes_rendered=0)
sys.argv[0] = "lerobot-eval"
le.main()
"""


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
    ap.add_argument("--benchmark", choices=list(BENCHMARKS), default="libero")
    ap.add_argument("--task", default="", help="libero: the task (default: alphabet soup); metaworld: the tasks, "
                                                "comma-separated (default: all of MT10)")
    ap.add_argument("--lerobot-tasks", default="",
                    help="metaworld: the tasks lerobot-eval scores, comma-separated (default: --task's); its loop "
                         "costs several times gdbench's, so a session may score a subset there")
    ap.add_argument("--lerobot-parts", type=int, default=1,
                    help="metaworld: run lerobot-eval as this many processes at once, each on a share of the tasks")
    ap.add_argument("--demos", type=int, default=50, help="demos per task")
    ap.add_argument("--steps", type=int, default=3000, help="lerobot-train steps")
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--policy", choices=list(POLICIES), default="diffusion")
    ap.add_argument("--trials", type=int, default=50, help="trials per task through gdbench")
    ap.add_argument("--lerobot-trials", type=int, default=0,
                    help="episodes per task through lerobot-eval (default: --trials; paired LIBERO needs the same)")
    ap.add_argument("--lerobot-videos", action="store_true",
                    help="let lerobot-eval render its videos (its default; slower, the same successes)")
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--save-freq", type=int, default=0, help="lerobot-train checkpoints every N steps (0: at the end)")
    ap.add_argument("--checkpoint", default="", help="score this checkpoint folder instead of training one")
    args = ap.parse_args()
    bench = BENCHMARKS[args.benchmark]
    suite_name = bench["suite"]
    work = args.work.resolve()
    work.mkdir(parents=True, exist_ok=True)
    bin_ = REPO / ".venv" / "bin"
    lerobot_bin = REPO / ".venv-lerobot" / "bin"
    gl = {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "osmesa"), "PYOPENGL_PLATFORM": "osmesa"}
    sys.path.insert(0, str(REPO))
    from gdbench.families import load_suite
    from gdbench.policies.lerobot import child_env

    suite = load_suite(suite_name)
    tasks = [args.task or bench["task"]] if args.benchmark == "libero" else (
        args.task.split(",") if args.task else list(suite.task_names))
    for t in tasks:
        suite.task(t)  # an unknown name is an error naming the suite's tasks, before any work
    le_tasks = args.lerobot_tasks.split(",") if args.lerobot_tasks and args.benchmark == "metaworld" else tasks
    if not set(le_tasks) <= set(tasks):
        raise SystemExit(f"--lerobot-tasks {sorted(set(le_tasks) - set(tasks))} are not among the tasks {tasks}")
    lenv = {**child_env(), **gl, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "2")}
    ckpt_given = Path(args.checkpoint).resolve() if args.checkpoint else None
    timings: dict[str, float] = {}

    demos = work / "demos" / suite_name
    if not (work / "demos.done").exists() and ckpt_given is None:
        timings["demos"] = sh([str(bin_ / "gdbench"), "demos", "--suite", suite_name,
                               *[a for t in tasks for a in ("--task", t)], "--episodes", str(args.demos),
                               *bench["demo_args"], "--out", str(work / "demos")], {**os.environ, **gl},
                              work / "demos.log")
        (work / "demos.done").touch()
    dataset = work / "dataset"
    if not dataset.exists() and ckpt_given is None:
        timings["export"] = sh([str(bin_ / "gdbench"), "export-lerobot",
                                *[str(demos / f"{t}.hdf5") for t in tasks], "--out", str(dataset)],
                               {**os.environ, **gl})
    train = work / "train"
    ckpt = ckpt_given or train / "checkpoints" / "last" / "pretrained_model"
    if not ckpt.exists():
        timings["train"] = sh([str(lerobot_bin / "lerobot-train"), f"--dataset.repo_id=gdbench/{suite_name}",
                               f"--dataset.root={dataset}", "--dataset.video_backend=pyav", *POLICIES[args.policy],
                               "--policy.device=cpu", "--policy.push_to_hub=false",
                               "--policy.pretrained_backbone_weights=null", f"--steps={args.steps}",
                               f"--batch_size={args.batch}", f"--save_freq={args.save_freq or args.steps}",
                               "--log_freq=100", "--num_workers=2", "--wandb.enable=false", f"--seed={args.seed}",
                               f"--output_dir={train}"], lenv, work / "train.log")

    import gdbench

    le_trials = args.lerobot_trials or args.trials
    le_dir = work / "lerobot_eval"
    le_procs: list[tuple[subprocess.Popen, Path]] = []
    t_le = time.perf_counter()
    if not (le_dir / "eval_info.json").exists():  # LeRobot's side runs beside gdbench's, on the other core
        env = {**lenv, "OMP_NUM_THREADS": "1"}
        if args.benchmark == "libero":
            cfg = REPO / ".lerobot-libero"
            if not (cfg / ".gdbench-ready").exists():
                raise SystemExit("LeRobot's LIBERO env is not installed: run `make lerobot-libero`")
            env.update(PYTHONPATH=str(cfg / "site"), LIBERO_CONFIG_PATH=str(cfg / "config"))
            task_id = suite.task_names.index(tasks[0])
            parts = [["--env.type=libero", f"--env.task={bench['lerobot_suite']}", f"--env.task_ids=[{task_id}]",
                      "--env.observation_height=256", "--env.observation_width=256"]]
        else:  # LeRobot's Meta-World env names tasks by their v3 env (reach-v3, ...)
            k = max(1, min(args.lerobot_parts, len(le_tasks)))
            parts = [["--env.type=metaworld", "--env.task=" + ",".join(suite.task(t).env for t in le_tasks[i::k])]
                     for i in range(k)]
        runner = [str(lerobot_bin / "lerobot-eval")] if args.lerobot_videos else [str(lerobot_bin / "python"), "-c",
                                                                                  NO_VIDEOS]
        for i, env_args in enumerate(parts):
            part_dir = le_dir if len(parts) == 1 else le_dir / f"part{i}"
            if (part_dir / "eval_info.json").exists():
                continue  # done by an earlier, interrupted run of this script
            cmd = [*runner, *env_args, f"--policy.path={ckpt}", "--policy.device=cpu",
                   f"--eval.n_episodes={le_trials}", "--eval.batch_size=1", f"--output_dir={part_dir}"]
            print("+", " ".join(cmd), flush=True)
            log = open(work / f"lerobot_eval{'' if len(parts) == 1 else i}.log", "w")  # noqa: SIM115 - the process's
            le_procs.append((subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT), part_dir))
    gd_file = work / "gdbench.json"
    if not gd_file.exists():
        t0 = time.perf_counter()
        run = gdbench.evaluate(suite_name, "lerobot", policy_args={"path": str(ckpt)}, tasks=tasks,
                               trials=args.trials, workers=1, out=work / "results")
        timings["gdbench"] = time.perf_counter() - t0
        out: dict[str, dict[str, bool]] = {}
        for r in run.records:
            out.setdefault(r.task, {})[str(r.trial)] = r.success
        gd_file.write_text(json.dumps(out))
    ours = {task: {int(k): v for k, v in trials.items()} for task, trials in json.loads(gd_file.read_text()).items()}
    for proc, part_dir in le_procs:
        code = proc.wait()
        if code != 0:
            raise SystemExit(f"lerobot-eval failed ({code}) for {part_dir}; see its log in {work}")
    if le_procs:
        timings["lerobot-eval"] = time.perf_counter() - t_le
    if not (le_dir / "eval_info.json").exists():  # the parts' tasks, as one lerobot-eval would list them
        per_task = [pt for part in sorted(le_dir.glob("part*/eval_info.json"))
                    for pt in json.loads(part.read_text())["per_task"]]
        (le_dir / "eval_info.json").write_text(json.dumps({"per_task": per_task}, indent=2))
    per_task = json.loads((le_dir / "eval_info.json").read_text())["per_task"]
    # LIBERO: one group (the suite), its task_ids as asked; Meta-World: one group a task (its env name), task_id 0
    key = ({t: (bench["lerobot_suite"], suite.task_names.index(t)) for t in tasks} if args.benchmark == "libero"
           else {t: (suite.task(t).env, 0) for t in le_tasks})
    found = {(pt["task_group"], pt["task_id"]): pt for pt in per_task}
    missing = [k for k in key.values() if k not in found]
    if missing:
        raise SystemExit(f"lerobot-eval reported no {missing}; it reported {sorted(found)}")
    theirs = {t: dict(enumerate(bool(x) for x in found[key[t]]["metrics"]["successes"])) for t in key}
    kind = json.loads((ckpt / "config.json").read_text()).get("type", "?")
    trained = (f"{args.steps} steps x batch {args.batch} on {args.demos} expert demos a task" if ckpt_given is None
               else f"the given checkpoint {ckpt}")
    print(f"\n{kind} ({trained}) on {suite_name}")
    if args.benchmark == "libero":
        report_paired(tasks[0], ours[tasks[0]], theirs[tasks[0]])
    else:
        report_unpaired(le_tasks, ours, theirs)
        rest = [t for t in tasks if t not in theirs]
        if rest:
            print("gdbench only (not scored by lerobot-eval here): " + ", ".join(
                f"{t} {sum(ours[t].values())}/{len(ours[t])}" for t in rest))
    if timings:
        print("seconds:", {k: round(v) for k, v in timings.items()})


def _rate(k: int, n: int) -> str:
    from gdbench.report.stats import wilson_interval

    lo, hi = wilson_interval(k, n)
    return f"{100 * k / n:5.1f}% ({k:>3}/{n:<3}) [{100 * lo:5.1f}, {100 * hi:5.1f}]"


def report_paired(task: str, ours: dict[int, bool], theirs: dict[int, bool]) -> None:
    from gdbench.report.stats import mcnemar_exact

    trials = sorted(set(ours) & set(theirs))
    n = len(trials)
    b = sum(ours[t] and not theirs[t] for t in trials)
    c = sum(theirs[t] and not ours[t] for t in trials)
    print(f"{task}, init states 0..{n - 1} (success, Wilson 95%)")
    print(f"{'gdbench (openpi protocol)':36} {_rate(sum(ours[t] for t in trials), n)}")
    print(f"{'lerobot-eval (LeRobot LIBERO env)':36} {_rate(sum(theirs[t] for t in trials), n)}")
    print(f"per-trial agreement {n - b - c}/{n}; discordant: {b} gdbench only, {c} lerobot-eval only; "
          f"exact McNemar p = {mcnemar_exact(b, c):.3f}")


def report_unpaired(tasks: list[str], ours: dict[str, dict[int, bool]], theirs: dict[str, dict[int, bool]]) -> None:
    from gdbench.report.stats import fisher_exact

    print(f"{'task':22} {'gdbench (frozen trials)':34} {'lerobot-eval (its seeded draws)':34} Fisher p")
    totals = [0, 0, 0, 0]
    for t in tasks:
        ka, na = sum(ours[t].values()), len(ours[t])
        kb, nb = sum(theirs[t].values()), len(theirs[t])
        totals = [totals[0] + ka, totals[1] + na, totals[2] + kb, totals[3] + nb]
        print(f"{t:22} {_rate(ka, na):34} {_rate(kb, nb):34} {fisher_exact(ka, na, kb, nb):.3f}")
    ka, na, kb, nb = totals
    print(f"{'all':22} {_rate(ka, na):34} {_rate(kb, nb):34} {fisher_exact(ka, na, kb, nb):.3f}")


if __name__ == "__main__":
    main()
