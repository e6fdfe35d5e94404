"""PPO's likelihood ratio before any update, with Walker's stored clipped actions.

With `ppo.clip_actions` (Walker's adversarial configs, the original's `--clip-actions True`) the
rollout stores the sampled action clipped to [-1, 1] and keeps the log-probability of the raw
sample, as the original does (`ActionData.clip_action` runs after `dist.log_probs`). PPO's first
minibatch then sees ratio = pi(clip a) / pi_old(a), which is not 1 wherever a dimension was
clipped. For each policy this collects one training rollout (32 envs x 128 steps, the configs'
sizes, reset seed 1) with the stored-action rule of the run and reports, over its 4096
transitions: the fraction of action entries and of transitions with a clipped entry, and the
ratio under the same weights (no update yet): its median and the fraction outside PPO's clip
range [0.8, 1.2] (the clip fraction of an update's first minibatch). For comparison it gives
the same clip counts for the actions of the expert dataset the runs imitate.

python results/paper_budget/walker_ratio_check.py untrained <run>/checkpoints/<step> [...] \
    [--dataset_root=<lerobot_drail/walker_expert's folder>]

`untrained` is a freshly initialised policy (seed 1) of the first checkpoint's config.
"""

from __future__ import annotations

import argparse

import torch

from lerobot_drail.data.load import load_expert_transitions
from lerobot_drail.policies.ppo.modeling_ppo import PPOPolicy
from lerobot_drail.runs.checkpoint import find_checkpoint, load_policy, read_training_summary
from lerobot_drail.tasks import get_task
from lerobot_drail.training.rollout import RolloutCollector

N_ENVS, N_STEPS, CLIP_RANGE = 32, 128, 0.2


def ratio_stats(policy: PPOPolicy, env_options: dict) -> dict[str, float]:
    envs = get_task("walker").make_batched_env(N_ENVS, threads=1, **env_options)
    try:
        collector = RolloutCollector(envs, policy, N_STEPS, seed=1, clip_actions=True)
        torch.manual_seed(1)
        rollout = collector.collect()
    finally:
        envs.close()
    with torch.inference_mode():
        mean, _ = policy.forward_normalized(rollout.obs.flatten(0, 1))
        new_log_probs = policy.log_prob(mean, rollout.actions.flatten(0, 1))
        ratio = torch.exp(new_log_probs - rollout.log_probs.flatten())
        std = float(torch.exp(policy.log_std).mean())
    return {
        "action_std": std,
        **clip_counts(rollout.actions.flatten(0, 1)),
        "median_ratio": float(ratio.median()),
        "outside_clip_range": float(((ratio - 1).abs() > CLIP_RANGE).float().mean()),
    }


def clip_counts(actions: torch.Tensor) -> dict[str, float]:
    """Fractions of action entries, and of transitions with an entry, at the [-1, 1] bound."""
    at_bound = actions.abs() >= 1.0 - 1e-6
    return {
        "clipped_entries": float(at_bound.float().mean()),
        "clipped_transitions": float(at_bound.any(-1).float().mean()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policies", nargs="+", help="'untrained' or checkpoint references")
    parser.add_argument("--dataset_root", default=None, help="the expert dataset's folder")
    args = parser.parse_args()
    checkpoints = [ref for ref in args.policies if ref != "untrained"]
    if not checkpoints:
        parser.error("name at least one checkpoint (the untrained policy takes its config)")
    torch.set_num_threads(1)
    first = find_checkpoint(checkpoints[0])
    env_options = read_training_summary(first.pretrained_dir).get("env_options") or {}
    print(
        f"{'policy':<48} {'std':>5} {'clipped entries':>15} {'clipped steps':>13} "
        f"{'median ratio':>12} {'outside 0.8-1.2':>15}"
    )
    if args.dataset_root:
        expert = load_expert_transitions(args.dataset_root, get_task("walker"), trim_at_success=False)
        c = clip_counts(expert.actions)
        print(
            f"{'expert dataset (' + str(len(expert.actions)) + ' transitions)':<48} {'':>5} "
            f"{c['clipped_entries']:>15.1%} {c['clipped_transitions']:>13.1%}"
        )
    for ref in args.policies:
        if ref == "untrained":
            config = load_policy(first)[0].config
            torch.manual_seed(1)
            policy = PPOPolicy(config).eval()
        else:
            policy = load_policy(find_checkpoint(ref))[0]
        s = ratio_stats(policy, env_options)
        print(
            f"{ref:<48} {s['action_std']:>5.2f} {s['clipped_entries']:>15.1%} "
            f"{s['clipped_transitions']:>13.1%} {s['median_ratio']:>12.3f} {s['outside_clip_range']:>15.1%}"
        )


if __name__ == "__main__":
    main()
