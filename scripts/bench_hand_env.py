"""Env steps per second of HandRotate against gymnasium-robotics' own env, same run.

One env each, uniformly random actions (seeded), a reset every 50 steps (and on success for
HandRotate). Baselines: gymnasium-robotics' `HandManipulateBlockRotateZDense-v1` (unwrapped,
so no wrapper checks) stepped the same way, and the bare MuJoCo floor (`mj_step` of 20 substeps,
no observation, no resets). Rounds alternate the three so load changes hit them alike; the
median round is reported. Pause other work on the machine first.

    python scripts/bench_hand_env.py --steps 2000 --rounds 3 --out results/hand_env_speed
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import sys
import time
from pathlib import Path

import gymnasium as gym
import gymnasium_robotics
import mujoco
import numpy as np

from lerobot_drail.tasks.hand import HandRotateEnv

HORIZON = 50


def bench_ours(steps: int, seed: int) -> float:
    env = HandRotateEnv(noise=1.5)
    actions = np.random.default_rng(seed).uniform(-1, 1, (steps, 20)).astype(np.float32)
    env.reset(seed=seed)
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def bench_gymnasium_robotics(steps: int, seed: int) -> float:
    gym.register_envs(gymnasium_robotics)
    env = gym.make("HandManipulateBlockRotateZDense-v1").unwrapped
    actions = np.random.default_rng(seed).uniform(-1, 1, (steps, 20)).astype(np.float32)
    env.reset(seed=seed)
    start = time.perf_counter()
    for t, a in enumerate(actions, 1):
        _, _, _, _, info = env.step(a)
        if info["is_success"] or t % HORIZON == 0:
            env.reset()
    return steps / (time.perf_counter() - start)


def bench_mujoco_floor(steps: int, seed: int) -> float:
    env = HandRotateEnv(noise=1.5)
    env.reset(seed=seed)
    model, data = env.hand.model, env.hand.data
    start = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(model, data, nstep=env.hand.n_substeps)
    return steps / (time.perf_counter() - start)


BENCHES = {
    "HandRotateEnv (ours)": bench_ours,
    "gymnasium-robotics HandManipulateBlockRotateZDense-v1": bench_gymnasium_robotics,
    "bare mj_step x20 (floor)": bench_mujoco_floor,
}


def _cpu_model() -> str:
    cpuinfo = Path("/proc/cpuinfo")
    for line in cpuinfo.read_text().splitlines() if cpuinfo.exists() else []:
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("results/hand_env_speed"))
    args = parser.parse_args(argv)
    if args.steps <= 0 or args.rounds <= 0:
        parser.error("--steps and --rounds must be positive")
    load_before = os.getloadavg()[0]
    rates: dict[str, list[float]] = {name: [] for name in BENCHES}
    for _ in range(args.rounds):
        for name, bench in BENCHES.items():
            rates[name].append(bench(args.steps, args.seed))
    median = {name: float(np.median(r)) for name, r in rates.items()}
    base = median["gymnasium-robotics HandManipulateBlockRotateZDense-v1"]
    command = "python " + " ".join(shlex.quote(a) for a in [sys.argv[0], *(argv or sys.argv[1:])])
    machine = f"{_cpu_model()}, {os.cpu_count()} cores, MuJoCo {mujoco.__version__}"
    lines = [
        "# HandRotate env speed (one env, random actions)",
        "",
        f"Command: `{command}`",
        "",
        f"Machine: {machine}; single process. {args.steps} steps per round, {args.rounds} rounds "
        "alternating the rows; median round shown. Resets every 50 steps (and on success for "
        "HandRotate) are included in the time, except for the floor. 1-minute load average "
        f"{load_before:.1f} before and {os.getloadavg()[0]:.1f} after the run (2 cores: the rates "
        "are only comparable within this table).",
        "",
        "| env | steps/s (median) | all rounds | vs gymnasium-robotics |",
        "|---|---|---|---|",
    ]
    for name, r in rates.items():
        lines.append(
            f"| {name} | {median[name]:.0f} | {', '.join(f'{x:.0f}' for x in r)} | {median[name] / base:.2f}x |"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    payload = {
        "command": command,
        "machine": machine,
        "load_average_before_after": [load_before, os.getloadavg()[0]],
        "steps": args.steps,
        "rates": rates,
        "median": median,
    }
    args.out.with_suffix(".json").write_text(json.dumps(payload, indent=2) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
