"""Where a FetchPick policy's failures are: over 100 episodes (seeds 1000-1099, the task's
training options, the stochastic policy as the trainer evaluates it), whether the object was
lifted (2 cm), the closest gripper-object distance, the final object-goal distance and the
object's start offset from the gripper, for successes and failures apart.

python results/paper_budget/fetch_pick_first_expert/fetch_pick_failures.py <run>/checkpoints/<step>
"""

import sys

import numpy as np

import lerobot_drail  # noqa: F401
from lerobot_drail.runs.checkpoint import load_policy
from lerobot_drail.runs.evaluation import policy_actions
from lerobot_drail.tasks import get_task

task = get_task("fetch_pick", {})
policy, pre, post, _ = load_policy(sys.argv[1])
device = next(policy.parameters()).device
env = task.make_env(**task.env_options(None))
rows = []
for seed in range(1000, 1100):
    obs, _ = env.reset(seed=seed)
    policy.reset()
    obj0, grip0, goal = obs[3:6].copy(), obs[0:3].copy(), obs[13:16].copy()
    lifted, closest, found = False, 9.0, False
    for _ in range(task.horizon):
        obs, _, term, trunc, info = env.step(policy_actions(policy, obs[None], task, device, pre, post)[0])
        closest = min(closest, float(np.linalg.norm(obs[6:9])))
        lifted = lifted or obs[5] > obj0[2] + 0.02
        found = found or bool(info.get("is_success"))
        if term or trunc:
            break
    rows.append(
        (
            found,
            lifted,
            closest,
            float(np.linalg.norm(obs[3:6] - goal)),
            *(obj0[:2] - grip0[:2]),
            goal[2] - obj0[2],
        )
    )
r = np.array(rows, dtype=float)
s = r[:, 0] > 0
print(f"success {s.mean():.0%}; lifted: success {r[s, 1].mean():.0%}, failure {r[~s, 1].mean():.0%}")
print(
    f"closest gripper-object distance median: success {np.median(r[s, 2]):.3f}, failure {np.median(r[~s, 2]):.3f}"
)
print(
    f"final object-goal distance median: success {np.median(r[s, 3]):.3f}, failure {np.median(r[~s, 3]):.3f}"
)
print(
    f"object offset |dx|,|dy| mean: success {np.abs(r[s, 4]).mean():.3f},{np.abs(r[s, 5]).mean():.3f}; failure {np.abs(r[~s, 4]).mean():.3f},{np.abs(r[~s, 5]).mean():.3f}"
)
print(f"goal height above object mean: success {r[s, 6].mean():.3f}, failure {r[~s, 6].mean():.3f}")
print("the first 10 failures: [success, lifted, closest, final goal distance, offset dx, dy, goal height]")
for row in r[~s][:10]:
    print(" ", np.round(row, 3).tolist())
