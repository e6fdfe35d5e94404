"""Env steps per second of AntReach against gymnasium's own Ant-v5, same run.

One env each, uniformly random actions (seeded), a reset every 50 steps (and on success for
AntReach). Baselines: gymnasium's `AntEnv` (v5, unwrapped) with the same 10 substeps per step
(0.1 s), stepped the same way; and the bare MuJoCo floor (`mj_step` of 10 substeps plus
`mj_rnePostConstraint` for the contact forces, no observation, no resets). Rounds alternate the
rows so load changes hit them alike; the median round is reported. Pause other work first.

    python scripts/bench_ant_env.py --steps 3000 --rounds 3 --out results/ant_env_speed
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

import mujoco
import numpy as np
from gymnasium.envs.mujoco.ant_v5 import AntEnv

from lerobot_drail.tasks.ant import FRAME_SKIP, HORIZON, AntReachEnv


def _actions(steps: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (steps, 8)).astype(np.float32)


def bench_ours(steps: int, seed: int) -> float:
    env = AntReachEnv(noise=0.03)
    actions = _actions(steps, seed)
    env.reset(seed=seed)
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def bench_gymnasium(steps: int, seed: int) -> float:
    env = AntEnv(frame_skip=FRAME_SKIP, terminate_when_unhealthy=False)
    actions = _actions(steps, seed)
    env.reset(seed=seed)
    start = time.perf_counter()
    for t, a in enumerate(actions, 1):
        env.step(a)
        if t % HORIZON == 0:
            env.reset()
    return steps / (time.perf_counter() - start)


def bench_mujoco_floor(steps: int, seed: int) -> float:
    env = AntReachEnv(noise=0.03)
    env.reset(seed=seed)
    model, data = env.model, env.data
    actions = _actions(steps, seed)
    start = time.perf_counter()
    for a in actions:
        data.ctrl[:] = a
        mujoco.mj_step(model, data, nstep=FRAME_SKIP)
        mujoco.mj_rnePostConstraint(model, data)
    return steps / (time.perf_counter() - start)


BENCHES = {
    "AntReachEnv (ours)": bench_ours,
    "gymnasium AntEnv v5, frame_skip 10": bench_gymnasium,
    "bare mj_step x10 + rnePostConstraint (floor)": bench_mujoco_floor,
}
BASELINE = "gymnasium AntEnv v5, frame_skip 10"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("results/ant_env_speed"))
    args = parser.parse_args(argv)
    if args.steps <= 0 or args.rounds <= 0:
        parser.error("--steps and --rounds must be positive")
    rates: dict[str, list[float]] = {name: [] for name in BENCHES}
    for _ in range(args.rounds):
        for name, bench in BENCHES.items():
            rates[name].append(bench(args.steps, args.seed))
    median = {name: float(np.median(r)) for name, r in rates.items()}
    base = median[BASELINE]
    command = "python " + " ".join(shlex.quote(a) for a in [sys.argv[0], *(argv or sys.argv[1:])])
    machine = (
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, MuJoCo {mujoco.__version__}"
    )
    lines = [
        "# AntReach env speed (one env, random actions)",
        "",
        f"Command: `{command}`",
        "",
        f"Machine: {machine}; single process. {args.steps} steps (0.1 s of simulation each) per "
        f"round, {args.rounds} rounds alternating the rows; median round shown. Resets every 50 "
        "steps (and on success for AntReach) are included in the time, except for the floor.",
        "",
        "| env | steps/s (median) | all rounds | vs gymnasium AntEnv |",
        "|---|---|---|---|",
    ]
    for name, r in rates.items():
        lines.append(
            f"| {name} | {median[name]:.0f} | {', '.join(f'{x:.0f}' for x in r)} | {median[name] / base:.2f}x |"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    payload = {"command": command, "machine": machine, "steps": args.steps, "rates": rates, "median": median}
    args.out.with_suffix(".json").write_text(json.dumps(payload, indent=2) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
