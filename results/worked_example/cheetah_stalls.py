"""Where a HalfCheetah-v5 policy's low-return episodes go: pitched up, then standing still.

python results/worked_example/cheetah_stalls.py <run>/checkpoints/last [...]

Rolls out each policy's mean action from reset seeds 1000 to 1019 for 1000 steps and prints,
per episode, the return, the largest torso pitch (qpos[2], radians; the demonstrations stay
within about +-0.4) and the distance covered in the last 500 steps (a stalled cheetah covers
none).
"""

import sys

import numpy as np
import torch

from lerobot_drail.runs.checkpoint import load_policy
from lerobot_drail.runs.evaluation import policy_actions
from lerobot_drail.tasks import get_task

task = get_task("gym:HalfCheetah-v5", {})
env = task.make_env(**task.env_options({}))  # as the evaluation makes it: actions clipped to the bounds
cheetah = env.env.unwrapped  # the MuJoCo env inside the task's wrapper
for checkpoint in sys.argv[1:]:
    policy, pre, post, _ = load_policy(checkpoint)
    policy.eval()
    print(checkpoint)
    for seed in range(1000, 1020):
        obs, _ = env.reset(seed=seed)
        total, x, pitch = 0.0, [], []
        with torch.inference_mode():
            for _ in range(1000):
                action = policy_actions(
                    policy, obs[None].astype(np.float32), task, torch.device("cpu"), pre, post
                )[0]
                obs, reward, *_ = env.step(action)
                total += reward
                x.append(cheetah.data.qpos[0])
                pitch.append(cheetah.data.qpos[2])
        print(
            f"  reset seed {seed}: return {total:7.1f}, largest pitch {max(pitch, key=abs):+.2f} rad,"
            f" last 500 steps cover {x[-1] - x[499]:6.1f} m"
        )
