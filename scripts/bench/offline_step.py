"""Training-step cost of the offline policies (BC, Diffusion Policy) with each optimizer.

One step = forward, backward, gradient-norm clip and optimizer step on a Maze-shaped minibatch
(batch 128 drawn from a fixed set of 9000 random 6-D states and 2-D actions, Maze's dataset
size), one torch thread. Baseline: the optimizer LeRobot builds from the policy's preset
(`AdamConfig.build`, what `lerobot-train` uses); against it fused Adam with the same
hyperparameters, without and with denormal flushing in its steps (`lerobot-drail-train` uses
the latter). Every row first trains `--warmup` steps, so that the optimizer state is in the
steady state of a long run (Adam moments of the diffusion policy's timestep tables turn
denormal after ~850 steps); rounds alternate the rows; the median round is reported.

    python scripts/bench/offline_step.py --steps 300 --rounds 5 --warmup 3000 --out results/offline_step/report
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import torch
from lerobot.configs.types import FeatureType, PolicyFeature

import lerobot_drail  # noqa: F401
from lerobot_drail.blocks.optim import build_optimizer
from lerobot_drail.policies.bc.configuration_bc import BCConfig
from lerobot_drail.policies.bc.modeling_bc import BCPolicy
from lerobot_drail.policies.diffusion_mlp.configuration_diffusion_mlp import DiffusionMLPConfig
from lerobot_drail.policies.diffusion_mlp.modeling_diffusion_mlp import DiffusionMLPPolicy

FEATURES = {
    "input_features": {"observation.state": PolicyFeature(FeatureType.STATE, (6,))},
    "output_features": {"action": PolicyFeature(FeatureType.ACTION, (2,))},
}
BATCH = 128
DATASET_SIZE = 9000
KINDS = {
    "preset": "LeRobot preset (`AdamConfig.build`)",
    "fused": "fused Adam, denormals kept",
    "fused_flush": "fused Adam, denormals flushed (lerobot-drail-train)",
}


def make_optimizer(policy, kind: str) -> torch.optim.Optimizer:
    if kind == "preset":
        return policy.config.get_optimizer_preset().build(policy.get_optim_params())
    return build_optimizer(
        policy.get_optim_params(), policy.config.get_optimizer_preset(), flush_denormals=kind == "fused_flush"
    )


def steps_per_s(policy, optimizer: torch.optim.Optimizer, data: dict, steps: int) -> float:
    clip = policy.config.get_optimizer_preset().grad_clip_norm
    start = time.perf_counter()
    for _ in range(steps):
        idx = torch.randint(0, DATASET_SIZE, (BATCH,))
        loss, _ = policy.forward({key: values[idx] for key, values in data.items()})
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), clip, foreach=True)
        optimizer.step()
        loss.item()
    return steps / (time.perf_counter() - start)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=3000)
    ap.add_argument("--out", default="results/offline_step/report")
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    data = {
        "observation.state": torch.randn(DATASET_SIZE, 6),
        "action": torch.rand(DATASET_SIZE, 2) * 2 - 1,
    }
    policies = {
        "bc": lambda: BCPolicy(BCConfig(**FEATURES, hidden_dims=[256, 256])),
        "diffusion_mlp": lambda: DiffusionMLPPolicy(
            DiffusionMLPConfig(**FEATURES, hidden_dims=[256, 256, 256])
        ),
    }
    runs = {}
    for name, make in policies.items():
        for kind in KINDS:
            policy = make().train()
            runs[(name, kind)] = (policy, make_optimizer(policy, kind))
            steps_per_s(*runs[(name, kind)], data, args.warmup)
    rounds: dict[tuple[str, str], list[float]] = {key: [] for key in runs}
    for _ in range(args.rounds):
        for key, (policy, optimizer) in runs.items():
            rounds[key].append(steps_per_s(policy, optimizer, data, args.steps))
    load = os.getloadavg()[0]
    machine = (
        f"{platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}, 1 thread; "
        f"load average {load:.1f} at the end (other jobs on the machine)"
    )
    rows = []
    for name in policies:
        base = statistics.median(rounds[(name, "preset")])
        for kind in KINDS:
            median = statistics.median(rounds[(name, kind)])
            n_params = sum(p.numel() for p in runs[(name, kind)][0].parameters())
            rows.append(
                {
                    "policy": name,
                    "optimizer": kind,
                    "parameters": n_params,
                    "steps_per_s": median,
                    "all_rounds": rounds[(name, kind)],
                    "vs_preset": median / base,
                }
            )
    command = (
        "python scripts/bench/offline_step.py "
        + f"--steps {args.steps} --rounds {args.rounds} --warmup {args.warmup} --out {args.out}"
    )
    lines = [
        "# Offline training step: LeRobot's preset Adam against fused Adam, with and without denormal flushing",
        "",
        f"Command: `{command}`",
        "",
        f"Machine: {machine}. Batch {BATCH} from {DATASET_SIZE} random Maze-shaped samples (6-D state, "
        f"2-D action); {args.warmup} warm-up steps per row, then {args.steps} steps per round, "
        f"{args.rounds} rounds alternating the rows, median round shown.",
        "",
        "| policy | optimizer | parameters | steps/s (median) | all rounds | vs preset |",
        "|---|---|---:|---:|---|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['policy']} | {KINDS[r['optimizer']]} | {r['parameters']:,} | {r['steps_per_s']:.0f} | "
            f"{', '.join(f'{v:.0f}' for v in r['all_rounds'])} | {r['vs_preset']:.2f}x |"
        )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    out.with_suffix(".json").write_text(
        json.dumps({"command": command, "machine": machine, "rows": rows}, indent=2)
    )
    print("\n".join(lines))


if __name__ == "__main__":
    main()
