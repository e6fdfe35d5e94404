"""Batched env speed per task: the generic `BatchedEnv` over the task's gymnasium envs against the
task's lean runner (`TaskSpec.batched_env`, the one the trainer uses) and a bare `mj_step` loop,
in one run. CPU time per env step (`time.process_time`, so other load on the machine matters
less); each round measures every column in a rotated order, and the median round is reported.

Columns: `generic` and `lean` run the same envs from the same seed with the same uniformly random
actions (so the same trajectories and episode ends, resets included in the time); `bare` sets the
same controls (Fetch: the mocap moved from the gripper's pose, as its step does; the fingers are
left alone) and calls `mj_step` for the task's substeps (plus `mj_rnePostConstraint` where the
observation reads contact forces) on freshly reset envs, with no observation and no resets;
`overhead` is each runner's time outside `mj_step` (the same run with `mj_step` replaced by a
no-op: the simulation stands still, so episodes end only at the horizon).

    python scripts/bench/batched_env.py --task all --rounds 5 --out results/batched_env/report
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from time import process_time
from typing import Any

import mujoco
import numpy as np
from bench_report import cpu_model

from lerobot_drail.tasks import get_task, task_names
from lerobot_drail.tasks.base import BatchedEnv, TaskEnv


def set_ctrl(model: Any, data: Any, action: np.ndarray) -> None:
    data.ctrl[:] = action


def set_fetch_mocap(model: Any, data: Any, action: np.ndarray) -> None:
    """Fetch's action moves the mocap from the gripper's pose (its fingers are left alone)."""
    data.mocap_pos[0] = data.xpos[model.eq_obj2id[0]] + 0.05 * action[:3]
    data.mocap_quat[0] = data.xquat[model.eq_obj2id[0]] + (1.0, 0.0, 1.0, 0.0)


@dataclass(frozen=True)
class Sim:
    """How a task's env simulates one step: its MuJoCo (model, data), substeps, contact forces."""

    model_data: Callable[[Any], tuple[Any, Any]]
    substeps: int
    rne: bool  # the step ends with mj_rnePostConstraint (the observation reads contact forces)
    steps: int  # default batch steps per measurement
    control: Callable[[Any, Any, np.ndarray], None] = set_ctrl  # applies an action to (model, data)


def _fetch(env: Any) -> tuple[Any, Any]:
    return env.fetch.model, env.fetch.data


SIMS = {
    "maze": Sim(lambda env: (env.maze_env.point_env.model, env.maze_env.point_env.data), 1, False, 1000),
    "walker": Sim(lambda env: (env.walker.model, env.walker.data), 4, False, 300),
    "ant_reach": Sim(lambda env: (env.model, env.data), 10, True, 100),
    "fetch_push": Sim(_fetch, 20, False, 60, control=set_fetch_mocap),
    "fetch_pick": Sim(_fetch, 20, False, 60, control=set_fetch_mocap),
    # No lean runner (its env already steps MuJoCo itself); the floor for scripts/bench/throughput.py.
    "hand_rotate": Sim(lambda env: (env.hand.model, env.hand.data), 20, False, 60),
}


def run_us(env: BatchedEnv, actions: np.ndarray) -> tuple[float, int]:
    """(CPU us per env step, episode ends) over `actions` ([steps, envs, action_dim])."""
    env.reset(seed=0)
    ends = 0
    start = process_time()
    for batch in actions:
        out = env.step(batch)
        ends += int((out.terminated | out.truncated).sum())
    elapsed = process_time() - start
    env.close()
    return elapsed / (actions.shape[0] * actions.shape[1]) * 1e6, ends


def bare_us(
    envs: list[TaskEnv], sim: Sim, actions: np.ndarray, clock: Callable[[], float] = process_time
) -> float:
    """`clock` us per env step of the bare `mj_step` loop over freshly reset `envs`."""
    pairs = []
    for i, env in enumerate(envs):
        env.reset(seed=i)
        pairs.append(sim.model_data(env))
    actions = actions.astype(np.float64)
    start = clock()
    for batch in actions:
        for (model, data), action in zip(pairs, batch, strict=True):
            sim.control(model, data, action)
            mujoco.mj_step(model, data, nstep=sim.substeps)
            if sim.rne:
                mujoco.mj_rnePostConstraint(model, data)
    return (clock() - start) / (actions.shape[0] * actions.shape[1]) * 1e6


def overhead_us(make: Callable[[], BatchedEnv], actions: np.ndarray) -> float:
    """CPU us per env step outside `mj_step`: the runner with `mj_step` replaced by a no-op."""
    real = mujoco.mj_step
    mujoco.mj_step = lambda *args, **kwargs: None
    try:
        return run_us(make(), actions)[0]
    finally:
        mujoco.mj_step = real


def bench_task(name: str, n_envs: int, steps: int | None, rounds: int) -> dict[str, Any]:
    task, sim = get_task(name), SIMS[name]
    steps = steps or sim.steps
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, n_envs, task.action_dim)).astype(np.float32)

    def generic() -> BatchedEnv:
        return BatchedEnv([task.build_env() for _ in range(n_envs)])

    def lean() -> BatchedEnv:
        return task.make_batched_env(n_envs)

    measures: dict[str, Callable[[], float]] = {
        "generic_us": lambda: run_us(generic(), actions)[0],
        "lean_us": lambda: run_us(lean(), actions)[0],
        "bare_mj_step_us": lambda: bare_us([task.build_env() for _ in range(n_envs)], sim, actions),
        "generic_overhead_us": lambda: overhead_us(generic, actions),
        "lean_overhead_us": lambda: overhead_us(lean, actions),
    }
    keys = list(measures)
    rows = []
    for r in range(rounds):
        row = {}
        for key in keys[r % len(keys) :] + keys[: r % len(keys)]:
            row[key] = measures[key]()
        row["speedup"] = row["generic_us"] / row["lean_us"]
        rows.append(row)
    med = {k: statistics.median(row[k] for row in rows) for k in rows[0]}
    ends = run_us(lean(), actions)[1]
    return {
        "task": name,
        "n_envs": n_envs,
        "steps": steps,
        "episode_ends_per_1000_env_steps": 1000 * ends / (steps * n_envs),
        "substeps": sim.substeps,
        "rne_post_constraint": sim.rne,
        "rounds": rows,
        "median": med,
        "speedup_range": [min(r["speedup"] for r in rows), max(r["speedup"] for r in rows)],
    }


def main() -> None:
    lean_tasks = [n for n in task_names() if get_task(n).batched_env is not None and n in SIMS]
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="all", choices=["all", *lean_tasks])
    ap.add_argument("--n_envs", type=int, default=16)
    ap.add_argument("--steps", type=int, default=None, help="batch steps per measurement (default: per task)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--out", type=Path, default=Path("results/batched_env/report"))
    args = ap.parse_args()
    names = lean_tasks if args.task == "all" else [args.task]
    load_before = os.getloadavg()[0]
    results = [bench_task(name, args.n_envs, args.steps, args.rounds) for name in names]
    load_after = os.getloadavg()[0]
    machine = (
        f"{cpu_model()} ({platform.machine()}), {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"MuJoCo {mujoco.__version__}, numpy {np.__version__}; 1-minute load average {load_before:.1f} "
        f"before and {load_after:.1f} after"
    )
    command = "python " + " ".join(sys.argv)
    lines = [
        "# Batched env speed: CPU time per env step",
        "",
        f"Command: `{command}`. Machine: {machine}. {args.n_envs} envs, uniformly random actions, "
        f"median of {args.rounds} rounds (each round measures every column in a rotated order). "
        "Generic: `BatchedEnv` over the task's gymnasium envs; lean: the task's `batched_env` (what the "
        "trainer runs); both see the same trajectories, resets included. Bare: `mj_step` of the task's "
        "substeps (+ `mj_rnePostConstraint` where contact forces are observed), no observation, no resets. "
        "Overhead: the runner's time outside `mj_step` (`mj_step` replaced by a no-op: the simulation "
        "stands still, so episodes end only at the horizon). Lean vs generic: the median of the rounds' "
        "ratios (their range in brackets).",
        "",
        "| task | substeps | episode ends / 1000 steps | generic us | lean us | bare us | lean vs generic | "
        "overhead generic us | overhead lean us |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for res in results:
        med, (lo, hi) = res["median"], res["speedup_range"]
        lines.append(
            f"| {res['task']} | {res['substeps']}{' + rne' if res['rne_post_constraint'] else ''} | "
            f"{res['episode_ends_per_1000_env_steps']:.0f} | {med['generic_us']:.1f} | {med['lean_us']:.1f} | "
            f"{med['bare_mj_step_us']:.1f} | {med['speedup']:.2f}x ({lo:.2f}-{hi:.2f}) | {med['generic_overhead_us']:.1f} | "
            f"{med['lean_overhead_us']:.1f} |"
        )
    lines += ["", "All rounds (us per env step, generic / lean / bare):", ""]
    for res in results:
        rounds = ", ".join(
            f"{r['generic_us']:.0f} / {r['lean_us']:.0f} / {r['bare_mj_step_us']:.0f}" for r in res["rounds"]
        )
        lines.append(
            f"- {res['task']} ({res['steps']} steps x {res['n_envs']} envs per measurement): {rounds}"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    args.out.with_suffix(".json").write_text(
        json.dumps({"command": command, "machine": machine, "tasks": results}, indent=2) + "\n"
    )
    print("\n".join(lines))


if __name__ == "__main__":
    main()
