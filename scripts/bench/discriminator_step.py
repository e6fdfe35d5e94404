"""Discriminator phase of one online iteration (update + relabel) on Maze, per discriminator step kind.

One iteration's discriminator update is `training.online.update_discriminator`: with Maze's
configs (configs/maze/{drail,diffail}.yaml: batch 128, a 3 x 128 time-embedded MLP over 1000
diffusion steps, Adam lr 1e-3) and a rollout of 32 envs x 128 steps, 32 minibatch steps. The
relabel is `relabel_rewards` over the 4096 rollout transitions. Inputs are random Maze-shaped
tensors (6-D normalised states, 2-D actions; an expert set of `--expert-size` transitions, about
the Maze expert dataset's size): the cost does not depend on the values. Kinds
(`TrainConfig.discriminator_step`): "autograd" (the plain autograd step and relabel, the
reference), "fused" (hand-written backward of the denoiser, chunked relabel), "compiled" (the
fused step torch.compiled). Each kind has its own model and optimizer, first trained for
`--warmup` iterations (steady-state Adam moments; the compiled kind compiles then, timed
separately); then `--rounds` rounds each time `--iterations` iterations of every kind, the kinds'
order rotating from round to round so that load changes hit them alike; the tables give medians
over rounds of per-iteration wall time (perf_counter) and of the thread's CPU time (thread_time),
and the ratios to autograd within the same run.

    python scripts/bench/discriminator_step.py --rounds 5 --iterations 3 --warmup 10 --out results/discriminator_step/report
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import draccus
import torch
from lerobot.rewards.factory import make_reward_model

import lerobot_drail  # noqa: F401
from lerobot_drail.training.config import TrainConfig
from lerobot_drail.training.online import discriminator_step, relabel_rewards, update_discriminator

KINDS = ("autograd", "fused", "compiled")
OBS_DIM, ACTION_DIM = 6, 2


class MazeRollout:
    """The part of a rollout that the discriminator update and relabelling read."""

    def __init__(self, n_steps: int, n_envs: int, generator: torch.Generator):
        self.n_steps, self.n_envs = n_steps, n_envs
        self.obs = torch.randn(n_steps * n_envs, OBS_DIM, generator=generator)
        self.actions = torch.rand(n_steps * n_envs, ACTION_DIM, generator=generator) * 2 - 1
        self.rewards = torch.zeros(n_steps, n_envs)
        self.done = torch.zeros(n_steps, n_envs)

    def flat(self, name: str) -> torch.Tensor:
        return self.obs if name == "obs" else self.actions


def timed(fn, repeats: int) -> tuple[float, float]:
    """Mean wall and thread CPU seconds of `repeats` calls of `fn`."""
    wall, cpu = time.perf_counter(), time.thread_time()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - wall) / repeats, (time.thread_time() - cpu) / repeats


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--methods", nargs="+", default=["drail", "diffail"], choices=["drail", "diffail"])
    ap.add_argument("--kinds", nargs="+", default=list(KINDS), choices=KINDS)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--iterations", type=int, default=3, help="discriminator updates per kind and round")
    ap.add_argument("--relabels", type=int, default=5, help="relabel passes per kind and round")
    ap.add_argument("--warmup", type=int, default=10, help="untimed iterations per kind first")
    ap.add_argument("--expert-size", type=int, default=18000)
    ap.add_argument(
        "--threads", type=int, default=1, help="torch intra-op threads (the trainer's torch_threads)"
    )
    ap.add_argument(
        "--warm-compile-cache",
        action="store_true",
        help="reuse torch.compile's on-disk cache (default: a fresh one, so the compile time is a first run's)",
    )
    ap.add_argument("--out", default="results/discriminator_step/report")
    args = ap.parse_args()
    fresh_cache = None if args.warm_compile_cache else tempfile.mkdtemp(prefix="inductor_bench_")
    if fresh_cache:
        os.environ["TORCHINDUCTOR_CACHE_DIR"] = fresh_cache
    torch.set_num_threads(args.threads)
    load_before = os.getloadavg()
    generator = torch.Generator().manual_seed(0)
    expert_obs = torch.randn(args.expert_size, OBS_DIM, generator=generator)
    expert_actions = torch.rand(args.expert_size, ACTION_DIM, generator=generator) * 2 - 1

    runs, compile_s, setup = {}, {}, {}
    for method in args.methods:
        cfg = draccus.parse(TrainConfig, config_path=f"configs/maze/{method}.yaml", args=[])
        cfg.reward_model.set_dims(OBS_DIM, ACTION_DIM)
        rollout = MazeRollout(cfg.ppo.n_steps, cfg.ppo.n_envs, generator)
        n_updates = min(
            rollout.obs.shape[0] // cfg.reward_model.batch_size,
            args.expert_size // cfg.reward_model.batch_size,
        )
        setup[method] = {
            "hidden_dims": list(cfg.reward_model.hidden_dims),
            "batch_size": cfg.reward_model.batch_size,
            "num_diffusion_steps": cfg.reward_model.num_diffusion_steps,
            "rollout": [cfg.ppo.n_envs, cfg.ppo.n_steps],
            "steps_per_iteration": n_updates,
        }
        for kind in args.kinds:
            torch.manual_seed(1)
            model = make_reward_model(cfg.reward_model)
            optimizer = model.make_optimizer()
            step = discriminator_step(model, optimizer, kind)
            start = time.perf_counter()
            update_discriminator(model, optimizer, expert_obs, expert_actions, rollout, step)
            first = time.perf_counter() - start
            if kind == "compiled":
                compile_s[method] = first
            for _ in range(args.warmup - 1):
                update_discriminator(model, optimizer, expert_obs, expert_actions, rollout, step)
            runs[(method, kind)] = (model, optimizer, step, rollout)

    samples: dict[tuple[str, str], dict[str, list[float]]] = {
        key: {"disc_wall": [], "disc_cpu": [], "relabel_wall": [], "relabel_cpu": []} for key in runs
    }
    running_return = torch.zeros(runs[next(iter(runs))][3].n_envs)
    for r in range(args.rounds):
        for method in args.methods:
            kinds = args.kinds[r % len(args.kinds) :] + args.kinds[: r % len(args.kinds)]
            for kind in kinds:
                model, optimizer, step, rollout = runs[(method, kind)]
                wall, cpu = timed(
                    lambda m=model, o=optimizer, s=step, ro=rollout: update_discriminator(
                        m, o, expert_obs, expert_actions, ro, s
                    ),
                    args.iterations,
                )
                samples[(method, kind)]["disc_wall"].append(wall)
                samples[(method, kind)]["disc_cpu"].append(cpu)
                wall, cpu = timed(
                    lambda m=model, ro=rollout, k=kind: relabel_rewards(
                        m, ro, running_return, fused=k != "autograd"
                    ),
                    args.relabels,
                )
                samples[(method, kind)]["relabel_wall"].append(wall)
                samples[(method, kind)]["relabel_cpu"].append(cpu)
    load_after = os.getloadavg()

    rows = []
    for method in args.methods:
        base = {k: statistics.median(v) for k, v in samples[(method, args.kinds[0])].items()}
        for kind in args.kinds:
            med = {k: statistics.median(v) for k, v in samples[(method, kind)].items()}
            rows.append(
                {
                    "method": method,
                    "kind": kind,
                    "disc_ms_per_iteration_wall": med["disc_wall"] * 1e3,
                    "disc_ms_per_iteration_cpu": med["disc_cpu"] * 1e3,
                    "disc_ms_per_step_cpu": med["disc_cpu"] * 1e3 / setup[method]["steps_per_iteration"],
                    "relabel_ms_wall": med["relabel_wall"] * 1e3,
                    "relabel_ms_cpu": med["relabel_cpu"] * 1e3,
                    f"disc_speedup_wall_vs_{args.kinds[0]}": base["disc_wall"] / med["disc_wall"],
                    f"disc_speedup_cpu_vs_{args.kinds[0]}": base["disc_cpu"] / med["disc_cpu"],
                    f"relabel_speedup_wall_vs_{args.kinds[0]}": base["relabel_wall"] / med["relabel_wall"],
                    f"relabel_speedup_cpu_vs_{args.kinds[0]}": base["relabel_cpu"] / med["relabel_cpu"],
                    "rounds_ms": {
                        k: [v * 1e3 for v in values] for k, values in samples[(method, kind)].items()
                    },
                }
            )
    command = (
        "python scripts/bench/discriminator_step.py "
        f"--methods {' '.join(args.methods)} --kinds {' '.join(args.kinds)} --rounds {args.rounds} "
        f"--iterations {args.iterations} --relabels {args.relabels} --warmup {args.warmup} "
        f"--expert-size {args.expert_size} --threads {args.threads}"
        + (" --warm-compile-cache" if args.warm_compile_cache else "")
        + f" --out {args.out}"
    )
    cores = os.cpu_count() or 1
    busy = max(load_before[0], load_after[0]) > 0.5 * cores
    machine = {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cores": cores,
        "torch": torch.__version__,
        "threads": args.threads,
        "load_average_before": load_before,
        "load_average_after": load_after,
        "busy": busy,
    }
    base_kind = args.kinds[0]
    lines = [
        "# Discriminator phase of an online iteration on Maze: autograd against the fused step",
        "",
        f"Command: `{command}`",
        "",
        f"Machine: {machine['processor']}, {cores} cores, {machine['platform']}, torch {torch.__version__}, "
        f"{args.threads} torch thread(s); load average (1, 5, 15 min) "
        f"{', '.join(f'{v:.2f}' for v in load_before)} before and {', '.join(f'{v:.2f}' for v in load_after)} after.",
        "",
    ]
    if busy:
        lines += [
            f"**The machine was busy** (other jobs; load average above {cores // 2 or 1} on {cores} cores): every "
            "time is inflated and noisy, the wall times most (the process waits for a core). The CPU "
            "times (the benchmark thread's own) and the ratios between kinds within this run are the "
            "comparable figures; absolute numbers will differ on a quiet machine.",
            "",
        ]
    for method in args.methods:
        s = setup[method]
        lines.append(
            f"- {method}: denoiser {s['hidden_dims']}, {s['num_diffusion_steps']} diffusion steps, batch "
            f"{s['batch_size']} expert + {s['batch_size']} agent, rollout {s['rollout'][0]} envs x "
            f"{s['rollout'][1]} steps: {s['steps_per_iteration']} minibatch steps per iteration"
            + (
                f"; the compiled kind's first iteration (compiling, "
                f"{'warm' if args.warm_compile_cache else 'empty'} torch.compile cache) took {compile_s[method]:.0f} s"
                if method in compile_s
                else ""
            )
        )
    lines += [
        "",
        "The relabel has two paths only: autograd's `reward_normalized` and the fused chunked forward "
        "(`fused_reward_normalized`, which the fused and the compiled kinds both use).",
        "",
        f"Medians over {args.rounds} rounds of {args.iterations} iterations (discriminator) and "
        f"{args.relabels} passes (relabel) per kind; warm-up {args.warmup} iterations per kind.",
        "",
        f"| method | kind | discriminator ms/iteration (wall) | (CPU) | CPU ms/step | speedup vs {base_kind} (wall) | (CPU) "
        f"| relabel ms (wall) | (CPU) | relabel speedup (wall) | (CPU) |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for row in rows:
        lines.append(
            f"| {row['method']} | {row['kind']} | {row['disc_ms_per_iteration_wall']:.1f} | "
            f"{row['disc_ms_per_iteration_cpu']:.1f} | {row['disc_ms_per_step_cpu']:.2f} | "
            f"{row[f'disc_speedup_wall_vs_{base_kind}']:.2f}x | {row[f'disc_speedup_cpu_vs_{base_kind}']:.2f}x | "
            f"{row['relabel_ms_wall']:.1f} | {row['relabel_ms_cpu']:.1f} | "
            f"{row[f'relabel_speedup_wall_vs_{base_kind}']:.2f}x | {row[f'relabel_speedup_cpu_vs_{base_kind}']:.2f}x |"
        )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    payload = {"command": command, "machine": machine, "setup": setup, "compile_s": compile_s, "rows": rows}
    out.with_suffix(".json").write_text(json.dumps(payload, indent=2) + "\n")
    print("\n".join(lines))
    if fresh_cache:
        shutil.rmtree(fresh_cache, ignore_errors=True)


if __name__ == "__main__":
    main()
