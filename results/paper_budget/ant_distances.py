"""How close AntReach policies get to their goals: over 50 episodes (reset seeds 1000 to 1049),
the percentiles of the start, closest and final torso-to-goal distances (success: within 0.5 m
at some step), each checkpoint on the task options it was trained with.

python results/paper_budget/ant_distances.py random <run>/checkpoints/<step> [...]

`random` is uniform random actions. Empty options are the task's training options (noise 0.03).
"""

import sys

import numpy as np
import torch

from lerobot_drail.runs.checkpoint import find_checkpoint, load_policy, read_training_summary
from lerobot_drail.runs.evaluation import policy_actions
from lerobot_drail.tasks import get_task


def percentiles(values: list[float]) -> list[float]:
    return np.percentile(values, [10, 50, 90]).round(2).tolist()


for ref in sys.argv[1:]:
    policy = None
    options: dict = {}
    if ref != "random":
        checkpoint = find_checkpoint(ref)
        options = read_training_summary(checkpoint.pretrained_dir).get("env_options") or {}
        policy, pre, post, _ = load_policy(checkpoint)
        policy.eval()
    task = get_task("ant_reach", options)
    env = task.make_env(**task.env_options(options))
    rng = np.random.default_rng(0)
    start, closest, final = [], [], []
    for seed in range(1000, 1050):
        obs, _ = env.reset(seed=seed)
        distances = [env.distance()]
        with torch.inference_mode():
            for _ in range(50):
                if policy is None:
                    action = rng.uniform(-1, 1, task.action_dim)
                else:
                    batch = obs[None].astype(np.float32)
                    action = policy_actions(policy, batch, task, torch.device("cpu"), pre, post)[0]
                obs, _, terminated, truncated, _ = env.step(action)
                distances.append(env.distance())
                if terminated or truncated:
                    break
        start.append(distances[0])
        closest.append(min(distances))
        final.append(distances[-1])
    success = np.mean(np.array(closest) < 0.5)
    print(
        f"{ref}: options {options}; success {success:.0%}; distances (m, p10/p50/p90): "
        f"start {percentiles(start)}, closest {percentiles(closest)}, final {percentiles(final)}"
    )
