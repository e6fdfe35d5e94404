"""How close FetchPick's joints come to the ends of their ranges. The original's
`goal_prox/envs/viz/robot.xml` lacks `limited="true"` on seven arm / head joints that
gymnasium-robotics' robot.xml sets (both files limit the fingers through the
`robot0:fetchGripper` default class), so under the original's MuJoCo 2.1 (no `autolimits`)
those seven are unlimited; here they are limited. Over 50 episodes (reset seeds 1000 to 1049)
per source: each ranged joint's closest approach to either end of its range after every env
step, and the steps that end with a joint-limit constraint active; then the same episodes with
the seven unlimited (`jnt_limited` cleared): success, and how far the observations move from the
limited run's.

python results/paper_budget/fetch_pick_joint_limits.py expert random <run>/checkpoints/<step> [...]

`expert` is the recording expert on the recording options (episodes to the time limit); `random`
uniform random actions and a checkpoint act on the training options (noise 1.50), episodes
ending at success as in training.
"""

import sys

import mujoco
import numpy as np
import torch

from lerobot_drail.runs.checkpoint import find_checkpoint, load_policy, read_training_summary
from lerobot_drail.runs.evaluation import policy_actions
from lerobot_drail.tasks import get_task

JOINTS = (
    "torso_lift_joint",
    "head_pan_joint",
    "head_tilt_joint",
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_flex_joint",
    "wrist_flex_joint",
    # Limited in both files (the fetchGripper default class): reported, never unlimited.
    "r_gripper_finger_joint",
    "l_gripper_finger_joint",
)


def run(ref: str, unlimited: bool) -> dict:
    policy, expert = None, None
    task = get_task("fetch_pick")
    options = dict(task.train_options)
    if ref == "expert":
        options = dict(task.record_options)
        expert = task.make_expert(seed=0)
    elif ref != "random":
        checkpoint = find_checkpoint(ref)
        options = read_training_summary(checkpoint.pretrained_dir).get("env_options") or options
        policy, pre, post, _ = load_policy(checkpoint)
        policy.eval()
    env = task.make_env(**task.env_options(options))
    model, data = env.fetch.unwrapped.model, env.fetch.unwrapped.data
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"robot0:{name}") for name in JOINTS]
    if unlimited:
        model.jnt_limited[ids[:7]] = 0
    addr = [model.jnt_qposadr[i] for i in ids]
    low, high = model.jnt_range[ids, 0], model.jnt_range[ids, 1]
    closest, widest = np.full(len(ids), np.inf), np.full(len(ids), -np.inf)
    limit_steps, steps, successes = np.zeros(len(ids), dtype=int), 0, 0
    observations = []
    rng = np.random.default_rng(0)
    for seed in range(1000, 1050):
        obs, _ = env.reset(seed=seed)
        if expert is not None:
            expert.reset(env, obs)
        success, episode = False, [obs]
        with torch.inference_mode():
            while True:
                if expert is not None:
                    action = np.clip(expert.act(obs.astype(np.float32)), -1, 1)
                elif policy is None:
                    action = rng.uniform(-1, 1, task.action_dim)
                else:
                    batch = obs[None].astype(np.float32)
                    action = policy_actions(policy, batch, task, torch.device("cpu"), pre, post)[0]
                obs, _, terminated, truncated, info = env.step(action)
                episode.append(obs)
                q = data.qpos[addr]
                closest = np.minimum(closest, np.minimum(q - low, high - q))
                widest = np.maximum(widest, q)
                active = {
                    data.efc_id[k]
                    for k in range(data.nefc)
                    if data.efc_type[k] == mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT
                }
                limit_steps += [i in active for i in ids]
                steps += 1
                success |= bool(info.get("is_success", False))
                if terminated or truncated:
                    break
        successes += success
        observations.append(np.stack(episode))
    return {
        "options": options,
        "steps": steps,
        "success": successes / 50,
        "low": low,
        "high": high,
        "closest": closest,
        "widest": widest,
        "limit_steps": limit_steps,
        "observations": observations,
    }


for ref in sys.argv[1:]:
    limited, free = run(ref, unlimited=False), run(ref, unlimited=True)
    print(
        f"{ref}: options {limited['options']}; {limited['steps']} env steps, success {limited['success']:.0%}"
    )
    for k, name in enumerate(JOINTS):
        print(
            f"  {name:24s} range [{limited['low'][k]:+.4f}, {limited['high'][k]:+.4f}]  closest to an end "
            f"{limited['closest'][k]:+.4f}  steps at a limit {limited['limit_steps'][k]}"
        )
    # Same seeds; an episode compares over the steps both runs have.
    gaps = [
        np.abs(a[: min(len(a), len(b))] - b[: min(len(a), len(b))]).max(0)
        for a, b in zip(limited["observations"], free["observations"], strict=True)
    ]
    gap = np.max(gaps, axis=0)
    print(
        f"  the seven unlimited: {free['steps']} env steps, success {free['success']:.0%}; closest to an end "
        f"{np.round(free['closest'][:7], 4).tolist()}; largest observation change per entry over the same "
        f"seeds: {np.round(gap, 4).tolist()}"
    )
