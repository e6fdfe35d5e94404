"""The shipped AntReach expert's success at reset-noise levels: 30 episodes each (reset seeds
5000 to 5029, the expert's evaluation seeds; `--episodes` for more), the full 50 steps, acting as it records
(through the ant's symmetries, its mean action). Also the lowest torso up-axis z of each
episode (1 upright, -1 upside down), percentiles 10 and 50.

python results/paper_budget/ant_expert_noise.py 0 0.005 0.01 0.03
python results/paper_budget/ant_expert_noise.py --expert <run>/checkpoints/<step>/pretrained_model 0.03

`--expert` is another PPO policy folder acting the same way (through the symmetries).
"""

import argparse

import numpy as np

from lerobot_drail.tasks import get_task

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("noise", type=float, nargs="+")
parser.add_argument("--expert", default=None, help="a PPO policy folder (default: the shipped expert)")
parser.add_argument("--episodes", type=int, default=30, help="episodes per level, reset seeds from 5000")
args = parser.parse_args()
task = get_task("ant_reach", {})
for noise in args.noise:
    env = task.make_env(noise=noise, end_on_success=False)
    expert = task.make_expert(path=args.expert)
    successes, lowest_up = [], []
    for seed in range(5000, 5000 + args.episodes):
        obs, _ = env.reset(seed=seed)
        expert.reset(env, obs)
        found, up = False, 1.0
        for _ in range(50):
            obs, _, terminated, truncated, info = env.step(expert.act(obs))
            found = found or bool(info.get("is_success"))
            up = min(up, env.torso_up_z())
            if terminated or truncated:
                break
        successes.append(found)
        lowest_up.append(up)
    print(
        f"noise {noise}: expert success {np.mean(successes):.0%} of {len(successes)}; "
        f"lowest torso up-z p10/p50 {np.percentile(lowest_up, [10, 50]).round(2).tolist()}"
    )
