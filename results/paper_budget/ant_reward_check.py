"""What AntReach reward models reward: each model scores the expert's demonstrations and the
rollouts of several policies, and says whether, among a policy's own episodes, those that come
closer to the goal get more reward.

python results/paper_budget/ant_reward_check.py --models <run>/checkpoints/<step> [...] \
    --policies random <run>/checkpoints/<step> [...]

Each policy acts as in training: actions sampled from its Gaussian (the raw sample is what the
reward model scores, the env executes it clipped), 50 episodes from reset seeds 1000 to 1049 on
the task's training options (noise 0.03). Printed per (model, source): the mean reward per step
(the model's `predict_reward`, before the running return normalisation, which only rescales it;
diffusion rewards averaged over 8 draws), and for each policy the Spearman correlation between an
episode's mean reward and its closest distance to the goal (negative: episodes that get closer
are rewarded more), the same episodes' mean reward with each action replaced by the policy's
mean action (how much the sampling noise costs), and the mean reward of its successful and
failed episodes.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from lerobot_drail.data.load import load_expert_transitions
from lerobot_drail.io.repos import default_dataset_root
from lerobot_drail.rewards.scoring import make_adversarial_frame_scorer
from lerobot_drail.runs.checkpoint import find_checkpoint, load_policy
from lerobot_drail.scripts.score import load_reward_model, resolve_reward_dir
from lerobot_drail.tasks import get_task

EPISODE_SEEDS = range(1000, 1050)


def expert_episodes() -> list[dict[str, np.ndarray]]:
    """The AntReach demonstrations as recorded, one dict per episode."""
    data = load_expert_transitions(
        default_dataset_root("lerobot_drail/ant_reach_expert"), trim_at_success=False
    )
    episode = data.episode_index.numpy()
    return [
        {"obs": data.obs[episode == e].numpy(), "actions": data.actions[episode == e].numpy()}
        for e in np.unique(episode)
    ]


def rollouts(ref: str) -> list[dict[str, np.ndarray]]:
    task = get_task("ant_reach", {})
    env = task.make_env(**task.env_options({}))
    rng = np.random.default_rng(0)
    policy = None
    if ref != "random":
        policy, _, _, _ = load_policy(find_checkpoint(ref))
        policy.eval()
    torch.manual_seed(0)
    episodes = []
    for seed in EPISODE_SEEDS:
        obs, _ = env.reset(seed=seed)
        observations, actions, means, distances = [], [], [], [env.distance()]
        for _ in range(50):
            if policy is None:
                action = mean = rng.uniform(-1, 1, task.action_dim).astype(np.float32)
            else:
                with torch.inference_mode():
                    obs_n = policy.obs_normalizer.normalize(torch.from_numpy(obs[None].astype(np.float32)))
                    mean = policy.forward_normalized(obs_n)[0][0].numpy()
                    action = (
                        mean + np.exp(policy.log_std.detach().numpy()) * torch.randn(task.action_dim).numpy()
                    )
            observations.append(obs.astype(np.float32))
            actions.append(action)
            means.append(mean)
            obs, _, terminated, truncated, _ = env.step(np.clip(action, -1.0, 1.0))
            distances.append(env.distance())
            if terminated or truncated:
                break
        episodes.append(
            {
                "obs": np.stack(observations),
                "actions": np.stack(actions),
                "mean_actions": np.stack(means),
                "closest": min(distances),
            }
        )
    return episodes


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    rank = lambda v: np.argsort(np.argsort(v))  # noqa: E731
    return float(np.corrcoef(rank(x), rank(y))[0, 1])


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--models", nargs="+", required=True)
    parser.add_argument("--policies", nargs="+", required=True)
    args = parser.parse_args()
    sources = {"expert demonstrations": expert_episodes()}
    for ref in args.policies:
        sources[ref] = rollouts(ref)
    for model_ref in args.models:
        model = load_reward_model(resolve_reward_dir(model_ref, None), "cpu")
        scorer = make_adversarial_frame_scorer(model)
        print(f"reward model {model_ref} ({model.config.type}):")
        for name, episodes in sources.items():
            means = np.array(
                [
                    scorer.score(torch.from_numpy(e["obs"]), torch.from_numpy(e["actions"]), seed=i).mean()
                    for i, e in enumerate(episodes)
                ]
            )
            line = f"  {name}: {len(episodes)} episodes, mean reward per step {means.mean():.3f}"
            if "closest" in episodes[0]:
                closest = np.array([e["closest"] for e in episodes])
                success = closest < 0.5
                line += (
                    f", success {success.mean():.0%}, median closest {np.median(closest):.2f} m"
                    f", spearman(episode reward, closest distance) {spearman(means, closest):+.2f}"
                )
                if name != "random":  # its "mean" action is the action itself
                    mean_actions = np.mean(
                        [
                            scorer.score(
                                torch.from_numpy(e["obs"]), torch.from_numpy(e["mean_actions"]), seed=i
                            ).mean()
                            for i, e in enumerate(episodes)
                        ]
                    )
                    line += f", with the policy's mean actions {mean_actions:.3f}"
                if success.any() and (~success).any():
                    line += f", reward successful {means[success].mean():.3f} / failed {means[~success].mean():.3f}"
            print(line, flush=True)


if __name__ == "__main__":
    main()
