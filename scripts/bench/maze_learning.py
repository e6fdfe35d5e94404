"""Learning benchmark: success rate against env steps for one method on one task, several seeds.

Runs `lerobot-drail-train` once per seed (in parallel with --jobs, each resumable: re-running
the same command continues unfinished runs from their last checkpoint), then writes a table
(markdown + JSON) and a plot of the periodic evaluations (100 episodes each).

    python scripts/bench/maze_learning.py --config configs/maze/drail.yaml --seeds 1 2 3 \
        --total_env_steps 5000000 --eval_every 500000 --jobs 3 --out results/maze_drail_learning
    python scripts/bench/maze_learning.py ... --report_only   # table and plot from existing runs
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path


def run_dir(runs: Path, seed: int) -> Path:
    return runs / f"seed{seed}"


def launch(
    config: str, seed: int, runs: Path, total: int | None, eval_every: int | None, extra: list[str]
) -> subprocess.Popen:
    """Start (or resume) one training run; `total=None` keeps the config's budget (offline runs)."""
    out = run_dir(runs, seed)
    resume = (out / "checkpoints" / "last").exists()
    budget = []
    if total is not None:
        budget = [
            f"--total_env_steps={total}",
            f"--eval.every_env_steps={eval_every}",
            f"--save_every_env_steps={eval_every}",
        ]
    cmd = [
        sys.executable,
        "-m",
        "lerobot_drail.scripts.train",
        f"--config_path={config}",
        f"--seed={seed}",
        *budget,
        f"--output_dir={out}",
        "--progress=false",
        *extra,
    ]
    if resume:
        cmd.append("--resume=true")
    elif out.exists():
        # A run stopped before its first checkpoint has nothing to resume from.
        print(f"restarting {out}: it has no checkpoint to resume from", flush=True)
        shutil.rmtree(out)
    runs.mkdir(parents=True, exist_ok=True)
    log = open(runs / f"seed{seed}.log", "a")  # noqa: SIM115
    print(("resuming " if resume else "starting ") + " ".join(cmd), flush=True)
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)


def run_queue(jobs: dict[str, Callable[[], subprocess.Popen]], parallel: int) -> list[str]:
    """Run the named job starters, at most `parallel` at a time; returns the names that failed."""
    pending = list(jobs)
    active: dict[str, subprocess.Popen] = {}
    failed = []
    while pending or active:
        while pending and len(active) < parallel:
            name = pending.pop(0)
            active[name] = jobs[name]()
        time.sleep(5)
        for name, proc in list(active.items()):
            if proc.poll() is not None:
                del active[name]
                if proc.returncode != 0:
                    failed.append(name)
                print(f"{name} finished with exit code {proc.returncode}", flush=True)
    return failed


def eval_curve(metrics_path: Path) -> list[tuple[int, float, float]]:
    """(env_steps, pc_success, wall_time_s) of every evaluation in a run's metrics.jsonl."""
    points, last_wall = [], 0.0
    for line in metrics_path.read_text().splitlines():
        record = json.loads(line)
        last_wall = record.get("wall_time_s", last_wall)
        if "eval_pc_success" in record:
            points.append((record["env_steps"], record["eval_pc_success"], last_wall))
    return points


def untrained_baseline(config: str, seeds: list[int]) -> list[float]:
    """Success rate of the untrained policy of each seed, with the same evaluation protocol."""
    import draccus
    import torch

    import lerobot_drail  # noqa: F401
    from lerobot_drail.configs import TrainConfig
    from lerobot_drail.tasks import get_task
    from lerobot_drail.training.online import configure_models
    from lerobot_drail.training.run import run_evaluation

    torch.set_num_threads(1)
    values = []
    for seed in seeds:
        cfg = draccus.parse(TrainConfig, config_path=config, args=[f"--seed={seed}"])
        torch.manual_seed(seed)
        policy, _ = configure_models(cfg, get_task(cfg.task))
        values.append(run_evaluation(policy, get_task(cfg.task), cfg)["overall"]["pc_success"])
    return values


def report(
    runs: Path,
    seeds: list[int],
    out: Path,
    title: str,
    command: str,
    note: str = "",
    config: str | None = None,
) -> None:
    curves = {
        s: eval_curve(run_dir(runs, s) / "metrics.jsonl")
        for s in seeds
        if (run_dir(runs, s) / "metrics.jsonl").exists()
    }
    steps = sorted({p[0] for c in curves.values() for p in c})
    rows = []
    if config is not None:
        base = untrained_baseline(config, list(curves))
        rows.append(
            {
                "env_steps": 0,
                "mean": statistics.fmean(base),
                "n_seeds": len(base),
                "per_seed": base,
                "std": statistics.pstdev(base) if len(base) > 1 else 0.0,
                "wall_time_s": 0.0,
                "note": "untrained policy (same-run baseline)",
            }
        )
    for step in steps:
        values = [p[1] for c in curves.values() for p in c if p[0] == step]
        walls = [p[2] for c in curves.values() for p in c if p[0] == step]
        mean = statistics.fmean(values)
        std = statistics.pstdev(values) if len(values) > 1 else 0.0
        rows.append(
            {
                "env_steps": step,
                "mean": mean,
                "std": std,
                "n_seeds": len(values),
                "per_seed": values,
                "wall_time_s": statistics.fmean(walls),
            }
        )
    out.parent.mkdir(parents=True, exist_ok=True)
    machine = f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_version()}"
    (out.with_suffix(".json")).write_text(
        json.dumps(
            {"title": title, "command": command, "machine": machine, "seeds": seeds, "rows": rows}, indent=2
        )
    )
    lines = [
        f"# {title}",
        "",
        f"Command: `{command}`",
        "",
        f"Machine: {machine}. Each point: 100 evaluation "
        "episodes (stochastic policy, frozen statistics, eval seeds from 1000, the task's training "
        "setting: all 26 cells for Maze, noise 1.50 for Fetch and HandRotate), mean +- std over seeds.",
        "",
        "| env steps | success rate (%) | seeds | per seed | mean wall time (s) |",
        "|---:|---:|---:|---|---:|",
    ]
    for r in rows:
        per_seed = ", ".join(f"{v:.0f}" for v in r["per_seed"])
        label = f"{r['env_steps']:,}" + (" (untrained)" if r.get("note") else "")
        lines.append(
            f"| {label} | {r['mean']:.1f} +- {r['std']:.1f} | {r['n_seeds']} | {per_seed} | {r['wall_time_s']:.0f} |"
        )
    if note:
        lines += ["", note]
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for seed, curve in curves.items():
        ax.plot([p[0] for p in curve], [p[1] for p in curve], alpha=0.35, lw=1, label=f"seed {seed}")
    if rows:
        xs = [r["env_steps"] for r in rows]
        means = [r["mean"] for r in rows]
        stds = [r["std"] for r in rows]
        ax.plot(xs, means, color="k", lw=2, label="mean")
        ax.fill_between(
            xs,
            [m - s for m, s in zip(means, stds, strict=True)],
            [m + s for m, s in zip(means, stds, strict=True)],
            color="k",
            alpha=0.1,
        )
    ax.set_xlabel("env steps")
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(0, 100)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out.with_suffix(".png"), dpi=120)
    print(f"wrote {out.with_suffix('.md')}, {out.with_suffix('.json')}, {out.with_suffix('.png')}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="configs/maze/drail.yaml")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--total_env_steps", type=int, default=5_000_000)
    ap.add_argument("--eval_every", type=int, default=500_000)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--runs", default="outputs/bench/maze_drail")
    ap.add_argument("--out", default="results/maze_drail_learning")
    ap.add_argument("--title", default="DRAIL on Maze: success rate vs env steps")
    ap.add_argument(
        "--note", default="", help="a sentence added under the table (e.g. how the runs shared the cores)"
    )
    ap.add_argument("--report_only", action="store_true")
    ap.add_argument("extra", nargs="*", help="extra lerobot-drail-train overrides, e.g. --dataset.root=...")
    args = ap.parse_args()
    runs, out = Path(args.runs), Path(args.out)
    command = "python " + " ".join(sys.argv)
    if not args.report_only:
        jobs = {
            f"seed {seed}": partial(
                launch, args.config, seed, runs, args.total_env_steps, args.eval_every, args.extra
            )
            for seed in args.seeds
        }
        failed = run_queue(jobs, args.jobs)
        if failed:
            print(f"{', '.join(failed)} failed; see {runs}/seed<k>.log", file=sys.stderr)
    report(runs, args.seeds, out, args.title, command, args.note, config=args.config)


if __name__ == "__main__":
    main()
