"""Maze env speed: the generic `BatchedEnv` over gymnasium-robotics envs against `MazeBatchedEnv`,
and a bare `mj_step`, in one run (CPU time per env step, so other load on the machine matters less).

    python scripts/bench/maze_env.py --n_envs 32 --steps 1000 --rounds 3 --out results/maze_env_speed
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

from lerobot_drail.tasks.base import BatchedEnv
from lerobot_drail.tasks.maze import MAZE


def per_env_step_us(env: BatchedEnv, actions: np.ndarray) -> float:
    env.reset(seed=0)
    start = time.process_time()
    for batch in actions:
        env.step(batch)
    return (time.process_time() - start) / actions.size * 2 * 1e6


def bare_mj_step_us(n: int) -> float:
    env = MAZE.make_env()
    env.reset(seed=0)
    model, data = env.maze_env.point_env.model, env.maze_env.point_env.data
    start = time.process_time()
    for _ in range(n):
        mujoco.mj_step(model, data)
    return (time.process_time() - start) / n * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n_envs", type=int, default=32)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--out", type=Path, default=Path("results/maze_env_speed"))
    args = ap.parse_args()
    actions = np.random.default_rng(0).uniform(-1, 1, (args.steps, args.n_envs, 2)).astype(np.float32)
    rows = []
    for _ in range(args.rounds):
        generic = per_env_step_us(BatchedEnv([MAZE.make_env() for _ in range(args.n_envs)]), actions)
        lean = per_env_step_us(MAZE.make_batched_env(args.n_envs), actions)
        bare = bare_mj_step_us(args.steps * args.n_envs)
        rows.append({"generic_us": generic, "lean_us": lean, "bare_mj_step_us": bare})
    med = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
    load = os.getloadavg()[0]
    machine = (
        f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"load average {load:.1f} at the end"
    )
    command = "python " + " ".join(sys.argv)
    lines = [
        "# Maze env speed: CPU time per env step",
        "",
        f"Command: `{command}`. Machine: {machine}. {args.n_envs} envs x {args.steps} uniform-random steps, "
        f"median of {args.rounds} rounds (each round measures all three in turn).",
        "",
        "| runner | us per env step | env steps/s (one core) | vs generic |",
        "|---|---:|---:|---:|",
        f"| `BatchedEnv` (gymnasium-robotics `PointMaze` per env) | {med['generic_us']:.1f} | "
        f"{1e6 / med['generic_us']:,.0f} | 1.00x |",
        f"| `MazeBatchedEnv` | {med['lean_us']:.1f} | {1e6 / med['lean_us']:,.0f} | "
        f"{med['generic_us'] / med['lean_us']:.2f}x |",
        f"| bare `mj_step` | {med['bare_mj_step_us']:.1f} | {1e6 / med['bare_mj_step_us']:,.0f} | "
        f"{med['generic_us'] / med['bare_mj_step_us']:.2f}x |",
    ]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    args.out.with_suffix(".json").write_text(
        json.dumps({"command": command, "machine": machine, "rounds": rows, "median": med}, indent=2)
    )
    print("\n".join(lines))


if __name__ == "__main__":
    main()
