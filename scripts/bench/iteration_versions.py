"""Training iterations of two code versions of one task's config, in the same run.

Each measurement is a separate process running one version's package (its worktree first on
`PYTHONPATH`, its own copy of the config, `configs/<task>/drail.yaml` unless `--config` names
another): it builds `OnlineLoop` with seed 0 on the same expert dataset and overrides, runs
`--warmup` iterations (first-call allocations, the GroupNorm kernel's load), then times
`--iterations` whole iterations (`OnlineLoop.iteration()`:
rollout, discriminator, relabel, PPO) and prints them as one JSON line. Rounds interleave the
versions (the order alternates per round); the report gives every round, the medians, the
per-phase split and the baseline / candidate ratio. With the same seed both versions draw the
same numbers, so the first iteration's statistics (discriminator loss, mean reward) are listed to
show that the versions compute the same training, to float rounding. (This script was
`car_racing_iteration.py` before it took other tasks; `--task` defaults to car_racing.)

    python scripts/bench/iteration_versions.py --baseline /work/wt/old5ba1 \\
        --data /work/bench_data/car_racing_expert --rounds 3 --out results/iteration_versions/car_racing_<change> \\
        -- --ppo.n_envs=8 --ppo.n_steps=32 --ppo.n_minibatches=2
    python scripts/bench/iteration_versions.py --task walker --config configs/walker/expert_ppo.yaml \\
        --baseline <worktree> --data <walker_expert> -- --torch_threads=2 --env_threads=2
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from bench_report import PHASES, cpu_model, phase_cells

STATS = ("disc_loss", "d_expert", "d_agent", "reward_mean")
ROOT = Path(__file__).resolve().parents[2]


def worker(args: argparse.Namespace) -> None:
    """Time iterations of the package on `sys.path` (run with cwd = its worktree)."""
    import logging

    import draccus
    import torch

    import lerobot_drail  # noqa: F401
    from lerobot_drail.tasks import get_task
    from lerobot_drail.training.online import OnlineLoop

    try:
        from lerobot_drail.training.config import TrainConfig
    except ImportError:  # a baseline from before the modules moved into their layers
        from lerobot_drail.configs import TrainConfig  # old-layout

    logging.getLogger("lerobot_drail.training.online").setLevel(logging.ERROR)
    overrides = [f"--task={args.task}"]
    if args.data is not None:
        overrides += [f"--dataset.root={args.data}", f"--dataset.repo_id=lerobot_drail/{args.task}_expert"]
    overrides += args.overrides
    cfg = draccus.parse(TrainConfig, config_path=config_path(args), args=overrides)
    cfg.resolve_paths()
    cfg.seed = 0
    torch.set_num_threads(cfg.torch_threads)
    torch.manual_seed(0)
    loop = OnlineLoop(cfg, get_task(args.task))
    records = []
    for i in range(args.warmup + args.iterations):
        start = time.perf_counter()
        record = loop.iteration()
        wall = time.perf_counter() - start
        if i == 0:
            first = {k: record.get(k) for k in STATS}
        if i >= args.warmup:
            records.append({"wall_s": wall, **{k: record[f"time_{k}_s"] for k in PHASES}})
    loop.close()
    out = {
        "lerobot_drail": str(Path(lerobot_drail.__file__).resolve().parent),
        "n_envs": cfg.ppo.n_envs,
        "n_steps": cfg.ppo.n_steps,
        "n_expert": None if loop.expert is None else int(loop.expert.obs.shape[0]),
        "torch_threads": cfg.torch_threads,
        "first_iteration": first,
        "iterations": records,
    }
    print("RESULT " + json.dumps(out), flush=True)


def run_worker(code: Path, args: argparse.Namespace) -> dict[str, Any]:
    """One measurement process of the version in worktree `code`."""
    env = {**os.environ, "PYTHONPATH": str(code)}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker"]
    cmd += ["--task", args.task, "--config", config_path(args)]
    if args.data is not None:
        cmd += ["--data", str(args.data)]
    cmd += ["--warmup", str(args.warmup), "--iterations", str(args.iterations), "--", *args.overrides]
    proc = subprocess.run(cmd, cwd=code, env=env, capture_output=True, text=True, check=False)
    lines = [line for line in proc.stdout.splitlines() if line.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"worker in {code} failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    return json.loads(lines[-1].removeprefix("RESULT "))


def config_path(args: argparse.Namespace) -> str:
    """The config, relative to each version's worktree."""
    return args.config or f"configs/{args.task}/drail.yaml"


def per_iteration(result: dict[str, Any]) -> dict[str, float]:
    """Mean seconds per iteration of one measurement: wall clock and each phase."""
    its = result["iterations"]
    return {k: statistics.fmean(it[k] for it in its) for k in ("wall_s", *PHASES)}


def write_report(res: dict[str, Any], out: Path) -> list[str]:
    names = ("baseline", "candidate")
    med = res["median"]
    settings = res["settings"]
    lines = [
        f"# {res['task']}: seconds per training iteration, two code versions in one run",
        "",
        f"Command: `{res['command']}`",
        "",
        f"Machine: {res['machine']}. Settings: {settings}.",
        "",
        f"Baseline: `{res['versions']['baseline']}`; candidate: `{res['versions']['candidate']}`.",
        "",
        "| round | " + " | ".join(f"{n} (s/iteration)" for n in names) + " | baseline / candidate |",
        "|---|---:|---:|---:|",
    ]
    for r, row in enumerate(res["rounds"]):
        b, c = row["baseline"]["wall_s"], row["candidate"]["wall_s"]
        lines.append(f"| {r} | {b:.2f} | {c:.2f} | {b / c:.2f}x |")
    lines += [
        "",
        "Medians over the rounds, seconds per iteration by phase (share of the iteration):",
        "",
        "| version | wall | " + " | ".join(PHASES) + " |",
        "|---|---:|" + "---:|" * len(PHASES),
    ]
    for n in names:
        lines.append(f"| {n} | {med[n]['wall_s']:.3f} | {phase_cells(med[n])} |")
    ratios = " | ".join(
        f"{med['baseline'][k] / med['candidate'][k]:.2f}x" if med["candidate"][k] > 0 else "-" for k in PHASES
    )
    lines.append(f"| baseline / candidate | {res['ratio']:.2f}x | {ratios} |")
    lines += ["", "First iteration's statistics (seed 0, same draws), per version:", ""]
    lines += ["| version | " + " | ".join(STATS) + " |", "|---|" + "---:|" * len(STATS)]
    for n in names:
        first = res["rounds"][0][n]["first_iteration"]
        lines.append(
            f"| {n} | " + " | ".join("-" if first[k] is None else f"{first[k]:.6g}" for k in STATS) + " |"
        )
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    out.with_suffix(".json").write_text(json.dumps(res, indent=2) + "\n")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", type=Path, help="worktree of the baseline version")
    ap.add_argument("--candidate", type=Path, default=ROOT, help="worktree of the candidate (this one)")
    ap.add_argument("--task", default="car_racing")
    ap.add_argument(
        "--config", default=None, help="config path in each worktree (default configs/<task>/drail.yaml)"
    )
    ap.add_argument("--data", type=Path, default=None, help="the task's expert dataset (LeRobot root)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--warmup", type=int, default=1, help="untimed iterations per process")
    ap.add_argument("--iterations", type=int, default=1, help="timed iterations per process")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("overrides", nargs="*", help="lerobot-drail-train overrides for both, after --")
    args = ap.parse_args()
    if args.worker:
        worker(args)
        return
    if args.baseline is None:
        ap.error("--baseline is required")
    versions = {"baseline": args.baseline.resolve(), "candidate": args.candidate.resolve()}
    rounds = []
    for r in range(args.rounds):
        order = list(versions) if r % 2 == 0 else list(reversed(versions))
        row = {}
        for name in order:
            result = run_worker(versions[name], args)
            row[name] = {**per_iteration(result), "first_iteration": result["first_iteration"], "raw": result}
            print(f"round {r} {name}: {row[name]['wall_s']:.2f} s/iteration", flush=True)
        rounds.append(row)
    median = {
        n: {k: statistics.median(row[n][k] for row in rounds) for k in ("wall_s", *PHASES)} for n in versions
    }
    sample = rounds[0]["candidate"]["raw"]
    load = os.getloadavg()
    expert = (
        "no expert data"
        if sample["n_expert"] is None
        else f"{sample['n_expert']} expert transitions ({args.data})"
    )
    import torch

    res = {
        "command": "python " + " ".join(sys.argv),
        "task": args.task,
        "machine": f"{cpu_model()} ({platform.machine()}), {os.cpu_count()} cores, Python "
        f"{platform.python_version()}, torch {torch.__version__}; 1-minute load average {load[0]:.2f} at the end",
        "settings": f"{config_path(args)} with {' '.join(args.overrides) or 'no overrides'}, "
        f"{sample['n_envs']} envs x {sample['n_steps']} steps, {expert}, "
        f"{sample['torch_threads']} torch thread(s), seed 0; per process {args.warmup} "
        f"warm-up and {args.iterations} timed iteration(s); {args.rounds} interleaved rounds",
        "versions": {k: str(v) for k, v in versions.items()},
        "rounds": rounds,
        "median": median,
        "ratio": median["baseline"]["wall_s"] / median["candidate"]["wall_s"],
        "load_average": load,
    }
    lines = write_report(res, args.out) if args.out else []
    print("\n".join(lines) or json.dumps(median, indent=2))


if __name__ == "__main__":
    main()
