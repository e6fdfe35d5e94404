"""Eval-time cost of the MLP diffusion policy's samplers against BC, in the same run.

One `select_action` call on a batch of Maze states (the 10 envs of an evaluation step), one
torch thread, medians over repeats:

    python scripts/bench/diffusion_sampler.py --steps 1000 100 50 10 --batch 10 --out results/diffusion_sampler/report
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

import torch
from lerobot.configs.types import FeatureType, PolicyFeature

import lerobot_drail  # noqa: F401
from lerobot_drail.policies.bc.configuration_bc import BCConfig
from lerobot_drail.policies.bc.modeling_bc import BCPolicy
from lerobot_drail.policies.diffusion_mlp.configuration_diffusion_mlp import DiffusionMLPConfig
from lerobot_drail.policies.diffusion_mlp.modeling_diffusion_mlp import DiffusionMLPPolicy

FEATURES = {
    "input_features": {"observation.state": PolicyFeature(FeatureType.STATE, (6,))},
    "output_features": {"action": PolicyFeature(FeatureType.ACTION, (2,))},
}


def time_call(policy, batch: dict[str, torch.Tensor], repeats: int) -> float:
    policy.select_action(batch)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        policy.select_action(batch)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, nargs="+", default=[1000, 100, 50, 10])
    ap.add_argument("--batch", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default="results/diffusion_sampler/report")
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    batch = {"observation.state": torch.randn(args.batch, 6)}
    bc = BCPolicy(BCConfig(**FEATURES)).eval()
    rows = [
        {"policy": "bc (baseline)", "sampling_steps": None, "ms_per_call": 1e3 * time_call(bc, batch, 50)}
    ]
    for steps in args.steps:
        policy = DiffusionMLPPolicy(
            DiffusionMLPConfig(sampling_steps=None if steps == 1000 else steps, **FEATURES)
        ).eval()
        seconds = time_call(policy, batch, args.repeats if steps > 100 else 5 * args.repeats)
        rows.append({"policy": "diffusion_mlp", "sampling_steps": steps, "ms_per_call": 1e3 * seconds})
        print(rows[-1], flush=True)
    for row in rows:
        row["x_bc"] = row["ms_per_call"] / rows[0]["ms_per_call"]
        # A 100-episode Maze evaluation with 10 envs makes at most 100 * 400 / 10 such calls.
        row["max_eval_min_100_episodes"] = row["ms_per_call"] * 4000 / 6e4
    command = "python " + " ".join(sys.argv)
    machine = f"{platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}, 1 thread, load {os.getloadavg()[0]:.2f}"
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(
        json.dumps({"command": command, "machine": machine, "rows": rows}, indent=2)
    )
    lines = [
        "# Eval-time cost of the MLP diffusion policy (Maze, 3x256 denoiser)",
        "",
        f"Command: `{command}`",
        "",
        f"Machine: {machine}. One `select_action` on {args.batch} states; median of repeats.",
        "",
        "| policy | sampler steps | ms per call | x BC | worst-case 100-episode eval (min) |",
        "|---|---:|---:|---:|---:|",
        *[
            f"| {r['policy']} | {r['sampling_steps'] or '-'} | {r['ms_per_call']:.2f} | {r['x_bc']:.0f} | "
            f"{r['max_eval_min_100_episodes']:.1f} |"
            for r in rows
        ],
    ]
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
