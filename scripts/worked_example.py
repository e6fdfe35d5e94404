#!/usr/bin/env python
"""The worked example of docs/your-own-task.md, start to end and resumable: for gymnasium's
Hopper-v5 and HalfCheetah-v5, a PPO expert trained on the env reward, its demonstrations, then
DRAIL, GAIL and BC from them over 3 seeds, with the same-run untrained baselines and every
return normalised by the expert's.

    python scripts/worked_example.py                       # everything (hours on 2 CPU cores)
    python scripts/worked_example.py --envs hopper --seeds 1
    python scripts/worked_example.py --dry_run             # the commands and what is done already
    python scripts/worked_example.py --train_args=--total_env_steps=4096 --train_args=--eval.n_episodes=2   # a smoke run

Run it again after an interruption: a finished step is skipped (a run with its final
evaluation, a dataset folder: the converter writes it whole or not at all), an unfinished run
resumes from its last checkpoint (`--resume=true`). Runs go seed-major (every env and method
gets seed 1 before any gets seed 2), so a partial result is a complete lower-seed table.

Layout under --out (default outputs/worked_example):
    experts/<env>/                         lerobot-drail-train --config=gym/<env>/expert_ppo
    demos/<env>/                           lerobot-drail-convert --source=policy:experts/<env>
    runs/<env>/<method>/seed<k>/           lerobot-drail-train --config=gym/<env>/<method>
    report.md, report.json, *.png          lerobot-drail-report runs --untrained=true
    normalized.md                          returns / the expert's return
"""

from __future__ import annotations

import argparse
import json
import shlex
import statistics
import subprocess
import sys
from pathlib import Path

ENVS = {"hopper": "gym:Hopper-v5", "half_cheetah": "gym:HalfCheetah-v5"}
METHODS = ("drail", "gail", "bc")
# Demonstrations per env: the paper's Walker protocol (5 episodes of the 1000-step horizon), the
# nearest of its tasks; GAIL's own paper used 4 to 25 trajectories on these envs.
N_DEMOS = 5
DEMO_SEED = 0

COMMANDS = {
    "train": "lerobot_drail.scripts.train",
    "convert": "lerobot_drail.scripts.convert",
    "report": "lerobot_drail.scripts.report",
}


def finished(run: Path) -> bool:
    """A run whose final evaluation is in its last checkpoint (as the sweeps judge it)."""
    return (run / "checkpoints" / "last" / "eval_info.json").is_file()


def command(name: str, args: list[str]) -> list[str]:
    return [sys.executable, "-m", COMMANDS[name], *args]


def shown(name: str, args: list[str]) -> str:
    return " ".join([f"lerobot-drail-{name}", *(shlex.quote(a) for a in args)])


def run(name: str, args: list[str], dry_run: bool) -> None:
    print(("would run: " if dry_run else "running: ") + shown(name, args), flush=True)
    if not dry_run:
        subprocess.run(command(name, args), check=True)


def train(config: str, out: Path, extra: list[str], dry_run: bool) -> None:
    if finished(out):
        print(f"done: {out}")
        return
    resume = ["--resume=true"] if out.is_dir() else []
    run("train", [f"--config={config}", f"--output_dir={out}", *resume, *extra], dry_run)


def plan(args: argparse.Namespace) -> None:
    out = Path(args.out)
    train_args = list(args.train_args)
    for env in args.envs:
        train(f"gym/{env}/expert_ppo", out / "experts" / env, train_args, args.dry_run)
    for env in args.envs:
        demos = out / "demos" / env
        if demos.is_dir():
            print(f"done: {demos}")
            continue
        source = f"--source=policy:{out / 'experts' / env}"
        run(
            "convert",
            [source, f"--n_episodes={args.demos}", f"--seed={DEMO_SEED}", f"--root={demos}"],
            args.dry_run,
        )
    for seed in args.seeds:
        for env in args.envs:
            for method in args.methods:
                folder = out / "runs" / env / method / f"seed{seed}"  # no ':' in a path
                extra = [f"--seed={seed}", f"--dataset.root={out / 'demos' / env}", *train_args]
                train(f"gym/{env}/{method}", folder, extra, args.dry_run)
    run("report", [str(out / "runs"), "--untrained=true", f"--out={out / 'report'}"], args.dry_run)
    if not args.dry_run:
        path = write_normalized(out, args.envs)
        print(f"wrote {path}")


def expert_return(out: Path, env: str) -> float:
    info = json.loads((out / "experts" / env / "checkpoints" / "last" / "eval_info.json").read_text())
    return float(info["overall"]["avg_sum_reward"])


def _spread(values: list[float], spec: str) -> str:
    """mean ± sample std, or the one value."""
    mean = format(statistics.mean(values), spec)
    return f"{mean} ± {format(statistics.stdev(values), spec)}" if len(values) > 1 else mean


def write_normalized(out: Path, envs: list[str]) -> Path:
    """`normalized.md`: per env and method (the untrained baseline included), the final return
    over seeds and the same divided by the expert's return."""
    runs = json.loads((out / "report.json").read_text())["runs"]
    lines = [
        "| env | method | seeds | return (mean ± std) | / expert (mean ± std) |",
        "|---|---|---|---|---|",
    ]
    for env in envs:
        expert = expert_return(out, env)
        lines.append(f"| {ENVS[env]} | expert (PPO) | 1 | {expert:.1f} | 1.000 |")
        methods = sorted({r["method"] for r in runs if r["task"] == ENVS[env]})
        for method in methods:
            finals = [r["final"] for r in runs if r["task"] == ENVS[env] and r["method"] == method]
            finals = [float(f) for f in finals if f is not None]
            if not finals:
                continue
            ratios = [f / expert for f in finals]
            lines.append(
                f"| {ENVS[env]} | {method} | {len(finals)} | {_spread(finals, '.1f')} | {_spread(ratios, '.3f')} |"
            )
    path = out / "normalized.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="outputs/worked_example")
    parser.add_argument("--envs", nargs="+", choices=sorted(ENVS), default=list(ENVS))
    parser.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[1, 2, 3])
    parser.add_argument("--demos", type=int, default=N_DEMOS, help="expert episodes recorded per env")
    parser.add_argument(
        "--train_args",
        action="append",
        default=[],
        help="an argument added to every lerobot-drail-train command (repeat it), e.g. --train_args=--total_env_steps=4096",
    )
    parser.add_argument("--dry_run", action="store_true", help="print the commands, run nothing")
    plan(parser.parse_args(argv))


if __name__ == "__main__":
    main()
