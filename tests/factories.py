"""Small builders shared by the tests."""

import json
import os
from pathlib import Path

import torch
from lerobot.configs.types import FeatureType, PolicyFeature

from lerobot_drail.checkpoint import save_policy
from lerobot_drail.policies.ppo.configuration_ppo import PPOConfig
from lerobot_drail.policies.ppo.modeling_ppo import PPOPolicy


def random_ppo(stochastic: bool = False, seed: int = 0, obs_dim: int = 6) -> PPOPolicy:
    torch.manual_seed(seed)
    config = PPOConfig(
        device="cpu",
        stochastic_eval=stochastic,
        input_features={"observation.state": PolicyFeature(FeatureType.STATE, (obs_dim,))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (2,))},
    )
    return PPOPolicy(config)


def make_run_checkpoint(
    root: Path, policy: PPOPolicy | None = None, obs_dim: int = 6, task: str = "maze", seed: int = 0
) -> PPOPolicy:
    """A `<run>/checkpoints/000001000/{pretrained_model,reward_model,training_state}` + `last`
    holding `policy` (random PPO weights by default)."""
    policy = policy or random_ppo(stochastic=True, seed=seed, obs_dim=obs_dim)
    step = root / "checkpoints" / "000001000"
    pretrained = step / "pretrained_model"
    save_policy(policy, pretrained)
    (pretrained / "train_config.json").write_text(json.dumps({"task": task, "method": "drail"}))
    summary = {
        "task": task,
        "method": "drail",
        "policy_type": "ppo",
        "env_steps": 1000,
        "seed": seed,
        "dataset": {
            "repo_id": "lerobot_drail/maze_expert",
            "root": "/data/maze",
            "n_episodes": 100,
            "n_transitions": 9000,
        },
        "wall_time_s": 1.0,
        "command": f"lerobot-drail-train --config_path=configs/{task}/drail.yaml --seed={seed}",
        "lerobot_drail_version": "0.1.0",
    }
    (pretrained / "training_summary.json").write_text(json.dumps(summary))
    (step / "reward_model").mkdir()
    (step / "reward_model" / "config.json").write_text(json.dumps({"type": "drail"}))
    (step / "training_state").mkdir()
    (step / "training_state" / "rng_state.safetensors").write_bytes(b"x")
    os.symlink(step.name, root / "checkpoints" / "last")
    return policy


def expert_and_random_maze_data(maze_task, maze_dataset):
    """Maze expert (obs, actions) and 2000 uniform-random-policy (obs, actions), raw tensors."""
    import numpy as np

    from lerobot_drail.data.load import load_expert_transitions

    expert = load_expert_transitions(maze_dataset, task=maze_task)
    env = maze_task.make_env()
    rng = np.random.default_rng(0)
    obs_list, act_list = [], []
    obs, _ = env.reset(seed=0)
    while len(obs_list) < 2000:
        action = rng.uniform(-1, 1, size=2).astype(np.float32)
        obs_list.append(obs)
        act_list.append(action)
        obs, _, term, trunc, _ = env.step(action)
        if term or trunc:
            obs, _ = env.reset()
    return expert.obs, expert.actions, torch.tensor(np.array(obs_list)), torch.tensor(np.array(act_list))
