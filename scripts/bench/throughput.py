"""Throughput benchmark: training env steps/s (an adversarial method + PPO, or PPO on the env
reward for a config with `reward_model: null`) against the raw step rate of the same batched env
with random actions, measured in the same run (interleaved rounds, medians), plus gymnasium's
SyncVectorEnv over the same envs for reference.

    python scripts/bench/throughput.py --task maze --config configs/maze/drail.yaml --rounds 3 \
        --out results/throughput_maze
    python scripts/bench/throughput.py --task walker --config configs/walker/expert_ppo.yaml \
        --rounds 3 --iterations 4 --out results/throughput_walker_ppo -- --compile=true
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

import draccus
import gymnasium as gym
import numpy as np
import torch

import lerobot_drail  # noqa: F401
from lerobot_drail.configs import TrainConfig
from lerobot_drail.tasks import get_task
from lerobot_drail.training.online import OnlineLoop


def raw_rate(envs, steps: int, rng: np.random.Generator) -> float:
    space = envs.single_action_space
    actions = rng.uniform(space.low, space.high, size=(steps, envs.num_envs, space.shape[0])).astype(
        np.float32
    )
    start = time.perf_counter()
    for a in actions:
        envs.step(a)
    return steps * envs.num_envs / (time.perf_counter() - start)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="maze")
    ap.add_argument("--config", default="configs/maze/drail.yaml")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--iterations", type=int, default=8, help="training iterations per round")
    ap.add_argument("--out", default="results/throughput_maze")
    ap.add_argument("overrides", nargs="*", help="lerobot-drail-train overrides, e.g. --dataset.root=...")
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    cfg = draccus.parse(TrainConfig, config_path=args.config, args=[f"--task={args.task}", *args.overrides])
    cfg.resolve_paths()
    task = get_task(cfg.task)
    hp = cfg.ppo
    rng = np.random.default_rng(0)

    cfg.seed = 0
    loop = OnlineLoop(cfg, task)
    raw_envs = task.make_batched_env(hp.n_envs)
    raw_envs.reset(seed=1)
    sync = gym.vector.SyncVectorEnv(
        [task.build_env for _ in range(hp.n_envs)],
        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
    )
    sync.reset(seed=2)

    def train_round(n: int) -> dict[str, float]:
        phases = {"rollout": 0.0, "discriminator": 0.0, "relabel": 0.0, "ppo": 0.0}
        start = time.perf_counter()
        for _ in range(n):
            record = loop.iteration()
            for k in phases:
                phases[k] += record[f"time_{k}_s"] / n
        phases["steps_per_s"] = n * hp.n_envs * hp.n_steps / (time.perf_counter() - start)
        return phases

    train_round(1)  # warm-up
    raw_rate(raw_envs, 32, rng)
    rounds = []
    for r in range(args.rounds):
        raw = raw_rate(raw_envs, 4 * hp.n_steps, rng)
        sync_rate = raw_rate(sync, 2 * hp.n_steps, rng)
        tr = train_round(args.iterations)
        rounds.append({"raw_steps_per_s": raw, "sync_vector_env_steps_per_s": sync_rate, **tr})
        print(
            f"round {r}: raw {raw:.0f}/s, SyncVectorEnv {sync_rate:.0f}/s, training {tr['steps_per_s']:.0f}/s "
            f"(ratio {tr['steps_per_s'] / raw:.3f})",
            flush=True,
        )
    med = {k: statistics.median(r[k] for r in rounds) for k in rounds[0]}
    ratios = [r["steps_per_s"] / r["raw_steps_per_s"] for r in rounds]
    result = {
        "command": "python " + " ".join(sys.argv),
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}, 1 thread",
        "task": task.name,
        "method": cfg.method,
        "n_envs": hp.n_envs,
        "n_steps": hp.n_steps,
        "rounds": rounds,
        "median": med,
        "ratio_median": statistics.median(ratios),
        "load_average": os.getloadavg(),
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(result, indent=2))
    per_iter = sum(med[k] for k in ("rollout", "discriminator", "relabel", "ppo"))
    lines = [
        f"# Training throughput: {cfg.method} + PPO on {task.name}"
        + (" (compiled PPO loss)" if cfg.compile else ""),
        "",
        f"Command: `{result['command']}`",
        "",
        f"Machine: {result['machine']}; load average at the end "
        f"{result['load_average'][0]:.2f}. Medians over {args.rounds} interleaved rounds "
        f"({args.iterations} iterations of {hp.n_envs} envs x {hp.n_steps} steps each).",
        "",
        "| measure | env steps/s |",
        "|---|---:|",
        f"| raw batched env, random actions ({hp.n_envs} envs) | {med['raw_steps_per_s']:.0f} |",
        f"| gymnasium SyncVectorEnv, same envs (reference) | {med['sync_vector_env_steps_per_s']:.0f} |",
        f"| training (rollout + discriminator + relabel + PPO) | {med['steps_per_s']:.0f} |",
        f"| **ratio training / raw** | **{result['ratio_median']:.3f}** |",
        "",
        "| phase of one iteration | seconds | share |",
        "|---|---:|---:|",
        *[
            f"| {k} | {med[k]:.3f} | {med[k] / per_iter:.0%} |"
            for k in ("rollout", "discriminator", "relabel", "ppo")
        ],
    ]
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
