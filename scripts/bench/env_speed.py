"""Env steps per second of a MuJoCo task against the simulator's own gymnasium env, same run.

One env each, uniformly random actions (seeded). Rows: our env (reset when its episode ends),
the reference gymnasium(-robotics) env unwrapped (no wrapper checks) and stepped the same way
with the task's reset rule, and the bare MuJoCo floor (`mj_step` of the env's substeps, no
observation, no resets). Rounds alternate the rows so load changes hit them alike; the median
round is reported, with each row's ratio to the reference. Pause other work first.

    python scripts/bench/env_speed.py --task ant_reach --steps 3000 --rounds 3
    python scripts/bench/env_speed.py --task hand_rotate --steps 2000 --rounds 3
    python scripts/bench/env_speed.py --task walker --steps 10000 --rounds 3
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from bench_report import cpu_model

from lerobot_drail.tasks import get_task


@dataclass(frozen=True)
class EnvBench:
    """One task's three rows and how its table is described."""

    title: str
    default_steps: int
    ours_name: str
    make_ours: Callable[[], Any]
    ref_name: str
    make_ref: Callable[[], Any]
    ref_resets: Callable[[int, bool, dict], bool]  # (step from 1, terminated, info) -> reset now
    ratio_label: str
    floor_name: str
    floor: Callable[[Any], Callable[[np.ndarray], None]]  # our reset env -> one bare step of an action
    resets: str  # what the timed resets are, for the table's text


def _ant_reach() -> EnvBench:
    from gymnasium.envs.mujoco.ant_v5 import AntEnv

    from lerobot_drail.tasks.ant import FRAME_SKIP, HORIZON, AntReachEnv

    def floor(env: AntReachEnv) -> Callable[[np.ndarray], None]:
        model, data = env.model, env.data

        def step(a: np.ndarray) -> None:
            data.ctrl[:] = a
            mujoco.mj_step(model, data, nstep=FRAME_SKIP)
            mujoco.mj_rnePostConstraint(model, data)  # the contact forces of the observation

        return step

    return EnvBench(
        title="AntReach",
        default_steps=3000,
        ours_name="AntReachEnv (ours)",
        make_ours=lambda: AntReachEnv(noise=0.03),
        ref_name="gymnasium AntEnv v5, frame_skip 10",
        make_ref=lambda: AntEnv(frame_skip=FRAME_SKIP, terminate_when_unhealthy=False),
        ref_resets=lambda t, terminated, info: t % HORIZON == 0,
        ratio_label="gymnasium AntEnv",
        floor_name="bare mj_step x10 + rnePostConstraint (floor)",
        floor=floor,
        resets="Resets every 50 steps (and on success for AntReach)",
    )


def _hand_rotate() -> EnvBench:
    import gymnasium as gym
    import gymnasium_robotics

    from lerobot_drail.tasks.hand import HandRotateEnv

    def reference() -> Any:
        gym.register_envs(gymnasium_robotics)
        return gym.make("HandManipulateBlockRotateZDense-v1").unwrapped

    def floor(env: HandRotateEnv) -> Callable[[np.ndarray], None]:
        model, data, nstep = env.hand.model, env.hand.data, env.hand.n_substeps
        return lambda a: mujoco.mj_step(model, data, nstep=nstep)

    return EnvBench(
        title="HandRotate",
        default_steps=2000,
        ours_name="HandRotateEnv (ours)",
        make_ours=lambda: HandRotateEnv(noise=1.5),
        ref_name="gymnasium-robotics HandManipulateBlockRotateZDense-v1",
        make_ref=reference,
        ref_resets=lambda t, terminated, info: bool(info["is_success"]) or t % 50 == 0,
        ratio_label="gymnasium-robotics",
        floor_name="bare mj_step x20 (floor)",
        floor=floor,
        resets="Resets every 50 steps (and on success for HandRotate)",
    )


def _walker() -> EnvBench:
    import gymnasium as gym

    from lerobot_drail.tasks.walker import HORIZON, WalkerEnv

    def floor(env: WalkerEnv) -> Callable[[np.ndarray], None]:
        model, data, nstep = env.walker.model, env.walker.data, env.walker.frame_skip

        def step(a: np.ndarray) -> None:
            data.ctrl[:] = a
            mujoco.mj_step(model, data, nstep=nstep)

        return step

    return EnvBench(
        title="Walker",
        default_steps=10000,
        ours_name="WalkerEnv (ours)",
        make_ours=WalkerEnv,
        ref_name="gymnasium Walker2d-v5",
        make_ref=lambda: gym.make("Walker2d-v5").unwrapped,
        ref_resets=lambda t, terminated, info: terminated or t % HORIZON == 0,
        ratio_label="gymnasium Walker2d-v5",
        floor_name="bare mj_step x4 (floor)",
        floor=floor,
        resets="Resets on a fall and every 1000 steps",
    )


TASKS: dict[str, Callable[[], EnvBench]] = {
    "ant_reach": _ant_reach,
    "hand_rotate": _hand_rotate,
    "walker": _walker,
}


def _actions(env: Any, steps: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (steps, env.action_space.shape[0])).astype(np.float32)


def bench_ours(make: Callable[[], Any], steps: int, seed: int) -> float:
    env = make()
    actions = _actions(env, steps, seed)
    env.reset(seed=seed)
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def bench_reference(
    make: Callable[[], Any], reset_now: Callable[[int, bool, dict], bool], steps: int, seed: int
) -> float:
    env = make()
    actions = _actions(env, steps, seed)
    env.reset(seed=seed)
    start = time.perf_counter()
    for t, a in enumerate(actions, 1):
        _, _, terminated, _, info = env.step(a)
        if reset_now(t, terminated, info):
            env.reset()
    return steps / (time.perf_counter() - start)


def bench_floor(
    make: Callable[[], Any], floor: Callable[[Any], Callable[[np.ndarray], None]], steps: int, seed: int
) -> float:
    env = make()
    env.reset(seed=seed)
    actions = _actions(env, steps, seed)
    step = floor(env)
    start = time.perf_counter()
    for a in actions:
        step(a)
    return steps / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--task", required=True, choices=sorted(TASKS))
    parser.add_argument("--steps", type=int, default=None, help="steps per row and round (per-task default)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None, help="default results/env_speed/<task>")
    args = parser.parse_args(argv)
    spec = TASKS[args.task]()
    steps = spec.default_steps if args.steps is None else args.steps
    out = args.out or Path(f"results/env_speed/{args.task}")
    if steps <= 0 or args.rounds <= 0:
        parser.error("--steps and --rounds must be positive")
    benches: dict[str, Callable[[], float]] = {
        spec.ours_name: lambda: bench_ours(spec.make_ours, steps, args.seed),
        spec.ref_name: lambda: bench_reference(spec.make_ref, spec.ref_resets, steps, args.seed),
        spec.floor_name: lambda: bench_floor(spec.make_ours, spec.floor, steps, args.seed),
    }
    load_before = os.getloadavg()[0]
    rates: dict[str, list[float]] = {name: [] for name in benches}
    for _ in range(args.rounds):
        for name, bench in benches.items():
            rates[name].append(bench())
    load_after = os.getloadavg()[0]
    median = {name: float(np.median(r)) for name, r in rates.items()}
    base = median[spec.ref_name]
    command = "python " + " ".join(shlex.quote(a) for a in [sys.argv[0], *(argv or sys.argv[1:])])
    machine = f"{cpu_model()}, {os.cpu_count()} cores, MuJoCo {mujoco.__version__}"
    dt = 1 / get_task(args.task).fps
    lines = [
        f"# {spec.title} env speed (one env, random actions)",
        "",
        f"Command: `{command}`",
        "",
        f"Machine: {machine}; single process. {steps} steps ({dt:g} s of simulation each) per round, "
        f"{args.rounds} rounds alternating the rows; median round shown. {spec.resets} are included "
        f"in the time, except for the floor. 1-minute load average {load_before:.1f} before and "
        f"{load_after:.1f} after the run (2 cores: the rates are only comparable within this table).",
        "",
        f"| env | steps/s (median) | all rounds | vs {spec.ratio_label} |",
        "|---|---|---|---|",
    ]
    for name, r in rates.items():
        lines.append(
            f"| {name} | {median[name]:.0f} | {', '.join(f'{x:.0f}' for x in r)} | {median[name] / base:.2f}x |"
        )
    payload = {
        "command": command,
        "machine": machine,
        "task": args.task,
        "load_average_before_after": [load_before, load_after],
        "steps": steps,
        "rounds": args.rounds,
        "seed": args.seed,
        "baseline": spec.ref_name,
        "rates": rates,
        "median": median,
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    out.with_suffix(".json").write_text(json.dumps(payload, indent=2) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
