"""Cost of one PPO update (`training.ppo.ppo_update`) on a Maze-sized rollout, per way of running
its minibatch steps.

The rollout is Maze DRAIL's (configs/maze/drail.yaml: 32 envs x 128 steps of 6-D states and 2-D
actions, 5 epochs of 32 minibatches of 128, the policy's 64-64 tanh trunks and fused Adam, as
`lerobot-drail-train` builds them), with random states and rewards and actions sampled from the
policy. The modes:

- eager: autograd's step (`ppo.fused_update=false`);
- compiled_loss: autograd's step on the torch.compile'd loss (`fused_update=false`, `compile=true`);
- fused: the hand-written step of `training.fused_ppo` (the default);
- fused_compiled: that step torch.compile'd (`compile=true`).

Each mode trains its own copy of the same policy; a warm-up update per mode (the compilation
for the compiled modes), then `--rounds` rounds that run one update of every mode in turn. Wall
and thread CPU time per update; the tables give medians over the rounds, per minibatch step
(update time / 160, GAE and the end-of-update diagnostics included) and as ratios. Before
timing, one update of every mode from the same weights and random state checks that they agree.

    python scripts/bench/ppo_update.py --rounds 9 --out results/ppo_update/report
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import os
import platform
import statistics
import time
from pathlib import Path

import draccus
import torch
from lerobot.configs.types import FeatureType, PolicyFeature

import lerobot_drail  # noqa: F401
from lerobot_drail.blocks.optim import build_optimizer
from lerobot_drail.policies.ppo.modeling_ppo import PPOPolicy
from lerobot_drail.training.config import TrainConfig
from lerobot_drail.training.ppo import compute_gae, ppo_update
from lerobot_drail.training.rollout import Rollout

OBS_DIM, ACTION_DIM = 6, 2
# mode: (ppo.fused_update, compile)
MODES = {
    "eager": (False, False),
    "compiled_loss": (False, True),
    "fused": (True, False),
    "fused_compiled": (True, True),
}


def make_rollout(policy: PPOPolicy, n_steps: int, n_envs: int, seed: int) -> Rollout:
    """Random normalised states and rewards, episode ends at Maze's rate (400-step horizon),
    actions, log-probs and values from `policy`."""
    g = torch.Generator().manual_seed(seed)
    rollout = Rollout.allocate(n_steps, n_envs, OBS_DIM, ACTION_DIM)
    rollout.obs.copy_(torch.randn(rollout.obs.shape, generator=g))
    rollout.rewards.copy_(torch.randn(rollout.rewards.shape, generator=g))
    rollout.done.copy_((torch.rand(rollout.done.shape, generator=g) < 1 / 400).float())
    with torch.no_grad():
        mean, values = policy.forward_normalized(rollout.flat("obs"))
        actions = mean + torch.randn(mean.shape, generator=g) * policy.log_std.exp()
        rollout.actions.copy_(actions.view(n_steps, n_envs, ACTION_DIM))
        rollout.log_probs.copy_(policy.log_prob(mean, actions).view(n_steps, n_envs))
        rollout.values.copy_(values.view(n_steps, n_envs))
        rollout.last_value.copy_(policy.forward_normalized(rollout.obs[-1])[1])
    return rollout


def timed_update(policy, optimizer, rollout, hp, compile_: bool) -> tuple[float, float, dict]:
    wall, cpu = time.perf_counter(), time.thread_time()
    stats = ppo_update(policy, optimizer, rollout, hp, compile=compile_)
    return time.perf_counter() - wall, time.thread_time() - cpu, stats


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="configs/maze/drail.yaml")
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--threads", type=int, default=1, help="torch threads (lerobot-drail-train's default: 1)")
    ap.add_argument("--modes", default=",".join(MODES), help="comma-separated subset of " + ", ".join(MODES))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="results/ppo_update/report")
    args = ap.parse_args()
    modes = args.modes.split(",")
    if unknown := set(modes) - set(MODES):
        ap.error(f"unknown modes {sorted(unknown)}")
    torch.set_num_threads(args.threads)
    load_before = os.getloadavg()

    cfg = draccus.parse(TrainConfig, config_path=args.config, args=[])
    hp = cfg.ppo
    cfg.policy.input_features = {"observation.state": PolicyFeature(FeatureType.STATE, (OBS_DIM,))}
    cfg.policy.output_features = {"action": PolicyFeature(FeatureType.ACTION, (ACTION_DIM,))}
    torch.manual_seed(args.seed)
    base = PPOPolicy(cfg.policy)
    rollout = make_rollout(base, hp.n_steps, hp.n_envs, args.seed)
    n_steps = hp.n_epochs * hp.n_minibatches

    def fresh(mode: str):
        fused, _ = MODES[mode]
        policy = copy.deepcopy(base)
        optimizer = build_optimizer(policy.get_optim_params(), cfg.policy.get_optimizer_preset())
        return policy, optimizer, dataclasses.replace(hp, fused_update=fused)

    # Agreement: one update of every mode from the same weights and random state.
    agreement, reference, first_s = {}, None, {}
    for mode in modes:
        policy, optimizer, mode_hp = fresh(mode)
        torch.manual_seed(args.seed + 1)
        first_s[mode], _, stats = timed_update(policy, optimizer, rollout, mode_hp, MODES[mode][1])
        weights = torch.cat([p.detach().reshape(-1) for p in policy.parameters()])
        if reference is None:
            reference = (mode, weights, stats)
        agreement[mode] = {
            "vs": reference[0],
            "max_abs_weight_difference": (weights - reference[1]).abs().max().item(),
            "max_abs_weight_change": (weights - torch.cat([p.reshape(-1) for p in base.parameters()]))
            .abs()
            .max()
            .item(),
            "rel_stat_differences": {
                k: abs(stats[k] - reference[2][k]) / max(abs(reference[2][k]), 1e-12) for k in stats
            },
        }

    runs = {}
    for mode in modes:  # a warm-up update each
        runs[mode] = fresh(mode)
        timed_update(*runs[mode][:2], rollout, runs[mode][2], MODES[mode][1])
    rounds: dict[str, list[dict[str, float]]] = {mode: [] for mode in modes}
    gae_ms: list[float] = []
    lr = cfg.policy.optimizer_lr
    for r in range(args.rounds):
        for mode in modes:
            policy, optimizer, mode_hp = runs[mode]
            optimizer.param_groups[0]["lr"] = lr * (1 - (r + 1) / (args.rounds + 1))  # linear decay
            wall, cpu, _ = timed_update(policy, optimizer, rollout, mode_hp, MODES[mode][1])
            rounds[mode].append({"wall_ms": 1e3 * wall, "cpu_ms": 1e3 * cpu})
        start = time.thread_time()
        compute_gae(
            rollout.rewards,
            rollout.values,
            rollout.done,
            rollout.bootstrap,
            rollout.last_value,
            hp.gamma,
            hp.gae_lambda,
        )
        gae_ms.append(1e3 * (time.thread_time() - start))
    load_after = os.getloadavg()

    median = {
        mode: {key: statistics.median(r[key] for r in rounds[mode]) for key in ("wall_ms", "cpu_ms")}
        for mode in modes
    }
    first = modes[0]
    rows = [
        {
            "mode": mode,
            "update_wall_ms": median[mode]["wall_ms"],
            "update_cpu_ms": median[mode]["cpu_ms"],
            "step_wall_ms": median[mode]["wall_ms"] / n_steps,
            "step_cpu_ms": median[mode]["cpu_ms"] / n_steps,
            f"wall_speedup_vs_{first}": median[first]["wall_ms"] / median[mode]["wall_ms"],
            f"cpu_speedup_vs_{first}": median[first]["cpu_ms"] / median[mode]["cpu_ms"],
            "first_update_s": first_s[mode],
            "rounds": rounds[mode],
        }
        for mode in modes
    ]
    command = f"python scripts/bench/ppo_update.py --rounds {args.rounds} --out {args.out}"
    for flag, default in (("config", "configs/maze/drail.yaml"), ("threads", 1), ("seed", 0)):
        if getattr(args, flag) != default:
            command += f" --{flag} {getattr(args, flag)}"
    if modes != list(MODES):
        command += f" --modes {args.modes}"
    machine = {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "load_average_before": [round(x, 2) for x in load_before],
        "load_average_after": [round(x, 2) for x in load_after],
    }
    busy = max(load_before[0], load_after[0]) > 0.5 * (os.cpu_count() or 1)
    lines = [
        "# PPO update: autograd, compiled loss and the fused minibatch step",
        "",
        f"Command: `{command}`",
        "",
        f"Machine: {machine['platform']}, {machine['cores']} cores, Python {machine['python']}, "
        f"torch {machine['torch']}, {machine['torch_threads']} torch thread(s); load average "
        f"{' '.join(f'{x:.2f}' for x in load_before)} before, {' '.join(f'{x:.2f}' for x in load_after)} after.",
    ]
    if busy:
        lines += [
            "",
            "The machine was busy with other jobs (load average above half the cores): wall times "
            "include waiting for a core, thread CPU times less so; compare the modes within this run "
            "(interleaved rounds), not with other runs.",
        ]
    lines += [
        "",
        f"One update: GAE, {hp.n_epochs} epochs x {hp.n_minibatches} minibatches of "
        f"{hp.n_envs * hp.n_steps // hp.n_minibatches} ({n_steps} steps) on {hp.n_envs} x {hp.n_steps} "
        f"transitions (configs/maze/drail.yaml), end-of-update diagnostics. Median of {args.rounds} "
        "rounds; per step = update / "
        f"{n_steps}. GAE alone: {statistics.median(gae_ms):.1f} ms CPU per update (median).",
        "",
        f"| mode | update ms (wall) | update ms (CPU) | per step ms (wall) | per step ms (CPU) | "
        f"vs {first} (wall) | vs {first} (CPU) | first update s (compilation) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for row in rows:
        lines.append(
            f"| {row['mode']} | {row['update_wall_ms']:.1f} | {row['update_cpu_ms']:.1f} | "
            f"{row['step_wall_ms']:.3f} | {row['step_cpu_ms']:.3f} | {row[f'wall_speedup_vs_{first}']:.2f}x | "
            f"{row[f'cpu_speedup_vs_{first}']:.2f}x | {row['first_update_s']:.1f} |"
        )
    lines += [
        "",
        f"Agreement after one update from the same weights and random state (vs {reference[0]}):",
        "",
        "| mode | max abs weight difference | max abs weight change in the update | "
        "largest relative difference of a statistic |",
        "|---|---:|---:|---|",
    ]
    for mode, a in agreement.items():
        key, value = max(a["rel_stat_differences"].items(), key=lambda kv: kv[1])
        lines.append(
            f"| {mode} | {a['max_abs_weight_difference']:.2e} | {a['max_abs_weight_change']:.2e} | "
            f"{value:.1e} ({key}) |"
        )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    out.with_suffix(".json").write_text(
        json.dumps(
            {
                "command": command,
                "machine": machine,
                "busy": busy,
                "n_steps_per_update": n_steps,
                "gae_cpu_ms": gae_ms,
                "rows": rows,
                "agreement": agreement,
            },
            indent=2,
        )
    )
    print("\n".join(lines))


if __name__ == "__main__":
    main()
