"""Per-step cost of the image models (CarRacing: 2 x 64 x 64 uint8 frames, 3-D action) against
the vector MLP models on Maze dims (6-D state, 2-D action), measured in the same run.

For every model: one training minibatch (forward + backward + optimizer step; 128 samples, and
128 expert + 128 agent samples for the discriminators), inference per env step for the policies
(one batched call for the 32 rollout envs, divided by 32), and reward relabelling per
transition for the reward models (one batched pass over 512 transitions, divided by 512). One
torch thread; each figure is the median of several repetitions after a warm-up. The machine's
background benchmark is paused while timing (`outputs/bench_bg.pgid`), as are any processes
given with --pause_pids; both are resumed afterwards, also on failure.

    python scripts/bench/vision_models.py --out results/vision_models/report
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import signal
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import torch
from lerobot.configs.types import FeatureType, PolicyFeature

import lerobot_drail  # noqa: F401
from lerobot_drail.policies.bc.configuration_bc import BCConfig
from lerobot_drail.policies.bc.modeling_bc import BCPolicy
from lerobot_drail.policies.diffusion_mlp.configuration_diffusion_mlp import DiffusionMLPConfig
from lerobot_drail.policies.diffusion_mlp.modeling_diffusion_mlp import DiffusionMLPPolicy
from lerobot_drail.policies.ppo.configuration_ppo import PPOConfig
from lerobot_drail.policies.ppo.modeling_ppo import PPOPolicy
from lerobot_drail.rewards.diffail.configuration_diffail import DiffAILConfig
from lerobot_drail.rewards.diffail.modeling_diffail import DiffAILRewardModel
from lerobot_drail.rewards.drail.configuration_drail import DrailConfig
from lerobot_drail.rewards.drail.modeling_drail import DrailRewardModel
from lerobot_drail.rewards.gail.configuration_gail import GAILConfig, GAILGPConfig
from lerobot_drail.rewards.gail.modeling_gail import GAILGPRewardModel, GAILRewardModel
from lerobot_drail.rewards.wail.configuration_wail import WAILConfig
from lerobot_drail.rewards.wail.modeling_wail import WAILRewardModel
from lerobot_drail.training.config import PPOHyperparameters
from lerobot_drail.training.ppo import ppo_loss

IMAGE = {"obs": (2, 64, 64), "action_dim": 3}
VECTOR = {"obs": (6,), "action_dim": 2}
MINIBATCH, ROLLOUT_ENVS, RELABEL = 128, 32, 256


def median_ms(fn: Callable[[], object], reps: int, warmup: int = 1) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1000.0 * statistics.median(times)


def observations(kind: dict, n: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    if len(kind["obs"]) == 3:
        return torch.randint(0, 256, (n, *kind["obs"]), dtype=torch.uint8, generator=g)
    return torch.randn(n, *kind["obs"], generator=g)


def obs_feature(kind: dict) -> dict[str, PolicyFeature]:
    if len(kind["obs"]) == 3:
        return {"observation.image": PolicyFeature(FeatureType.VISUAL, kind["obs"])}
    return {"observation.state": PolicyFeature(FeatureType.STATE, kind["obs"])}


def policy_configs(kind: dict) -> dict[str, tuple]:
    """The configs of configs/car_racing/*.yaml (image) and configs/maze/*.yaml (vector)."""
    image = len(kind["obs"]) == 3
    feats = {
        "input_features": obs_feature(kind),
        "output_features": {"action": PolicyFeature(FeatureType.ACTION, (kind["action_dim"],))},
    }
    return {
        "ppo": (PPOPolicy, PPOConfig(hidden_dims=[256] * 3 if image else [64, 64], **feats)),
        "bc": (BCPolicy, BCConfig(hidden_dims=[256] * 3 if image else [256, 256], **feats)),
        "diffusion_mlp": (DiffusionMLPPolicy, DiffusionMLPConfig(hidden_dims=[256] * 3, **feats)),
    }


def reward_configs(kind: dict) -> dict[str, tuple]:
    image = len(kind["obs"]) == 3
    mlp = {"hidden_dims": [256] * 3 if image else [64, 64]}
    out = {
        "drail": (DrailRewardModel, DrailConfig(hidden_dims=[128] * 3)),
        "diffail": (DiffAILRewardModel, DiffAILConfig(hidden_dims=[128] * 3)),
        "gail": (GAILRewardModel, GAILConfig(**mlp)),
        "gail_gp": (GAILGPRewardModel, GAILGPConfig(**mlp)),
        "wail": (WAILRewardModel, WAILConfig(**mlp)),
    }
    for _, config in out.values():
        config.set_dims(kind["obs"], kind["action_dim"])
    return out


def policy_steps(name, policy, config, obs, actions, env_obs) -> tuple[Callable, Callable]:
    """(one training minibatch, one batched inference call) of a policy."""
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-4)
    if name == "ppo":
        hp = PPOHyperparameters()
        with torch.no_grad():
            sample, log_prob, value = policy.sample_normalized(obs)
        adv, ret = torch.randn(obs.shape[0]), torch.randn(obs.shape[0])

        def loss_fn():
            return ppo_loss(policy, obs, sample, log_prob, value, adv, ret, hp)[0]

        def act():
            with torch.no_grad():
                policy.sample_normalized(env_obs)
    else:

        def loss_fn():
            return policy.forward({config.obs_key: obs, "action": actions})[0]

        def act():
            with torch.inference_mode():
                policy.select_action({config.obs_key: env_obs})

    def step():
        loss = loss_fn()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    return step, act


def bench_policies(kind: dict, reps: int) -> dict[str, dict[str, float]]:
    results = {}
    obs, actions = observations(kind, MINIBATCH), torch.rand(MINIBATCH, kind["action_dim"])
    env_obs = observations(kind, ROLLOUT_ENVS, seed=1)
    if len(kind["obs"]) == 3:
        env_obs = env_obs.float() / 255.0  # what LeRobot / evaluate_policy pass
    for name, (cls, config) in policy_configs(kind).items():
        torch.manual_seed(0)
        policy = cls(config)
        step, act = policy_steps(name, policy, config, obs, actions, env_obs)
        train_ms = median_ms(step, reps)
        # The full T = 1000 diffusion chain is slow: one timed call, no warm-up.
        slow = name == "diffusion_mlp"
        act_ms = median_ms(act, 1 if slow else reps, warmup=0 if slow else 1)
        results[name] = {
            "params": sum(p.numel() for p in policy.parameters()),
            "train_minibatch_ms": train_ms,
            "inference_per_env_step_ms": act_ms / ROLLOUT_ENVS,
        }
        print(f"  policy {name}: {results[name]}", flush=True)
    return results


def reward_steps(model, expert, agent, actions, relabel_obs, relabel_act) -> tuple[Callable, Callable]:
    """(one discriminator minibatch, one batched relabelling pass) of a reward model."""
    optimizer = model.make_optimizer()

    def step():
        loss, _ = model.discriminator_loss_normalized(expert, actions, agent, actions)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    def relabel():
        with torch.no_grad():
            model.reward_normalized(relabel_obs, relabel_act)

    return step, relabel


def bench_rewards(kind: dict, reps: int) -> dict[str, dict[str, float]]:
    results = {}
    expert, agent = observations(kind, MINIBATCH, 2), observations(kind, MINIBATCH, 3)
    actions = torch.rand(MINIBATCH, kind["action_dim"])
    relabel_obs, relabel_act = observations(kind, RELABEL, 4), torch.rand(RELABEL, kind["action_dim"])
    for name, (cls, config) in reward_configs(kind).items():
        torch.manual_seed(0)
        model = cls(config)
        step, relabel = reward_steps(model, expert, agent, actions, relabel_obs, relabel_act)
        results[name] = {
            "params": sum(p.numel() for p in model.parameters()),
            "train_minibatch_ms": median_ms(step, reps),
            "relabel_per_transition_ms": median_ms(relabel, reps) / RELABEL,
        }
        print(f"  reward {name}: {results[name]}", flush=True)
    return results


def signal_group(pgid_file: Path, sig: signal.Signals) -> None:
    if pgid_file.is_file():
        with contextlib.suppress(ProcessLookupError, ValueError, PermissionError):
            os.killpg(int(pgid_file.read_text().strip()), sig)


def signal_pids(pids: list[int], sig: signal.Signals) -> None:
    for pid in pids:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, sig)


def write_report(out: Path, data: dict) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(data, indent=2))
    img, vec = data["image"], data["vector"]
    lines = [
        "# Per-step cost of the image models (CarRacing) vs the vector models (Maze dims)",
        "",
        f"Command: `{data['command']}`",
        "",
        f"Machine: {data['machine']}; torch {data['torch']}, 1 thread; load average before timing "
        f"{data['load_before']}. Median of {data['reps']} repetitions. Image: 2 x 64 x 64 uint8 "
        "frames, 3-D action, the models of `configs/car_racing/`; vector: 6-D state, 2-D action, "
        "the models of `configs/maze/`. Training minibatch = forward + backward + optimizer step "
        f"on {MINIBATCH} samples ({MINIBATCH} expert + {MINIBATCH} agent for the discriminators); "
        f"inference = one batched call for {ROLLOUT_ENVS} envs / {ROLLOUT_ENVS}; relabelling = one "
        f"batched pass over {RELABEL} transitions / {RELABEL}. The diffusion policy's inference is "
        "the full 1000-step sampler.",
        "",
        "## Policies",
        "",
        "| policy | params (image) | train minibatch, image (ms) | vector (ms) | ratio | inference per env step, image (ms) | vector (ms) | ratio |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name in img["policies"]:
        i, v = img["policies"][name], vec["policies"][name]
        lines.append(
            f"| {name} | {i['params']:,} | {i['train_minibatch_ms']:.1f} | {v['train_minibatch_ms']:.2f} | "
            f"{i['train_minibatch_ms'] / v['train_minibatch_ms']:.0f}x | {i['inference_per_env_step_ms']:.3f} | "
            f"{v['inference_per_env_step_ms']:.3f} | {i['inference_per_env_step_ms'] / v['inference_per_env_step_ms']:.0f}x |"
        )
    lines += [
        "",
        "## Reward models",
        "",
        "| reward model | params (image) | train minibatch, image (ms) | vector (ms) | ratio | relabel per transition, image (ms) | vector (ms) | ratio |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name in img["rewards"]:
        i, v = img["rewards"][name], vec["rewards"][name]
        lines.append(
            f"| {name} | {i['params']:,} | {i['train_minibatch_ms']:.1f} | {v['train_minibatch_ms']:.2f} | "
            f"{i['train_minibatch_ms'] / v['train_minibatch_ms']:.0f}x | {i['relabel_per_transition_ms']:.3f} | "
            f"{v['relabel_per_transition_ms']:.4f} | {i['relabel_per_transition_ms'] / v['relabel_per_transition_ms']:.0f}x |"
        )
    rollout = 4096
    lines += [
        "",
        f"What one {rollout}-transition CarRacing iteration costs in model time (from the rows "
        "above, excluding the env): relabelling the rollout "
        + ", ".join(
            f"{n} {img['rewards'][n]['relabel_per_transition_ms'] * rollout / 1000:.1f} s"
            for n in img["rewards"]
        )
        + f"; 160 PPO minibatches {img['policies']['ppo']['train_minibatch_ms'] * 160 / 1000:.1f} s; acting "
        f"{img['policies']['ppo']['inference_per_env_step_ms'] * rollout / 1000:.1f} s.",
    ]
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print(f"wrote {out.with_suffix('.md')} and {out.with_suffix('.json')}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/vision_models/report")
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--pause_pids", type=int, nargs="*", default=[], help="also pause these processes")
    args = ap.parse_args()
    torch.set_num_threads(1)
    pgid_file = Path(__file__).resolve().parents[2] / "outputs" / "bench_bg.pgid"
    load_before = " ".join(f"{x:.2f}" for x in os.getloadavg())
    signal_group(pgid_file, signal.SIGSTOP)
    signal_pids(args.pause_pids, signal.SIGSTOP)
    try:
        time.sleep(2)
        data = {"command": "python " + " ".join(sys.argv), "reps": args.reps}
        for label, kind in (("vector", VECTOR), ("image", IMAGE)):
            print(f"{label}:", flush=True)
            data[label] = {
                "policies": bench_policies(kind, args.reps),
                "rewards": bench_rewards(kind, args.reps),
            }
    finally:
        signal_pids(args.pause_pids, signal.SIGCONT)
        signal_group(pgid_file, signal.SIGCONT)
    data["machine"] = f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"
    data["torch"] = torch.__version__
    data["load_before"] = load_before
    write_report(Path(args.out), data)


if __name__ == "__main__":
    main()
