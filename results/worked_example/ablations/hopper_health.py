"""When a Hopper-v5 policy first leaves the healthy range, rolled out without early termination.

python results/worked_example/ablations/hopper_health.py <run>/checkpoints/last
"""

import sys

import gymnasium as gym
import numpy as np
import torch

from lerobot_drail.runs.checkpoint import load_policy
from lerobot_drail.runs.evaluation import policy_actions
from lerobot_drail.tasks import get_task

policy, pre, post, _ = load_policy(sys.argv[1])
policy.eval()
task = get_task("gym:Hopper-v5", {"terminate_when_unhealthy": False})
env = gym.make("Hopper-v5", terminate_when_unhealthy=False)
hopper = env.unwrapped
for seed in (1000, 1001, 1002):
    obs, _ = env.reset(seed=seed)
    first = None
    with torch.inference_mode():
        for t in range(1000):
            action = policy_actions(
                policy, obs[None].astype(np.float32), task, torch.device("cpu"), pre, post
            )[0]
            obs, *_ = env.step(action)
            if first is None and not hopper.is_healthy:
                z, angle = hopper.data.qpos[1:3]
                first = f"step {t + 1}: height {z:.3f}, torso angle {angle:.3f} rad"
    print(
        f"reset seed {seed}: first unhealthy at {first or 'never'}; x after 1000 steps {hopper.data.qpos[0]:.2f}"
    )
