"""Small builders shared by the tests."""

import importlib.util
import json
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import draccus
import torch
from lerobot.configs.types import FeatureType, PolicyFeature

from lerobot_drail.policies.ppo.configuration_ppo import PPOConfig
from lerobot_drail.policies.ppo.modeling_ppo import PPOPolicy
from lerobot_drail.runs.checkpoint import save_policy
from lerobot_drail.training.config import TrainConfig

ROOT = Path(__file__).resolve().parents[1]


def load_script(relative_path: str):
    """A script of the repository (`scripts/...py`) imported as a module, once per session;
    it stays in `sys.modules` under its file name (dataclasses look their module up there)."""
    name = Path(relative_path).stem
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, ROOT / relative_path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


def random_ppo(stochastic: bool = False, seed: int = 0, obs_dim: int = 6) -> PPOPolicy:
    torch.manual_seed(seed)
    config = PPOConfig(
        device="cpu",
        stochastic_eval=stochastic,
        input_features={"observation.state": PolicyFeature(FeatureType.STATE, (obs_dim,))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (2,))},
    )
    return PPOPolicy(config)


def provenance_record(
    commits: tuple[str, ...] = ("a" * 40,), cpu: str = "Test CPU", dataset_sha256: str = "d" * 64
) -> dict[str, Any]:
    """A `provenance.json` by hand: one segment per commit, the k-th starting at env step 1000 k."""

    def segment(k: int, commit: str) -> dict[str, Any]:
        return {
            "started_at": {"env_steps": 1000 * k, "iteration": 10 * k},
            "time": "2025-01-01T00:00:00+00:00",
            "source": {"commit": commit, "dirty": False},
            "versions": {"lerobot_drail": "0.1.0", "lerobot": "0.7.1", "torch": "2.8.0", "python": "3.12.1"},
            "machine": {
                "host": "box",
                "cpu": cpu,
                "cpu_cores": 2,
                "system": "Linux",
                "device": "cpu",
                "gpu": None,
            },
            "dataset": {
                "repo_id": "lerobot_drail/maze_expert",
                "root": "/data/maze",
                "n_episodes": 100,
                "n_frames": 9000,
                "sha256": dataset_sha256,
                "record_command": "lerobot-drail-convert --task=maze --n_episodes=100 --seed=0",
                "record_options": {"task": "maze", "n_episodes": 100, "seed": 0},
            },
        }

    return {"format": 1, "segments": [segment(k, c) for k, c in enumerate(commits)]}


def make_run_checkpoint(
    root: Path,
    policy: PPOPolicy | None = None,
    obs_dim: int = 6,
    task: str = "maze",
    seed: int = 0,
    provenance: dict[str, Any] | None = None,
) -> PPOPolicy:
    """A `<run>/checkpoints/000001000/{pretrained_model,reward_model,training_state}` + `last`
    holding `policy` (random PPO weights by default) and, where given, `provenance` as its
    `provenance.json`."""
    policy = policy or random_ppo(stochastic=True, seed=seed, obs_dim=obs_dim)
    step = root / "checkpoints" / "000001000"
    pretrained = step / "pretrained_model"
    save_policy(policy, pretrained)
    if provenance is not None:
        (pretrained / "provenance.json").write_text(json.dumps(provenance))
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


def parse_train_config(config_path: str, options: dict[str, Any]) -> TrainConfig:
    """`TrainConfig` from a config file and `{"dotted.name": value}` command-line options."""
    return draccus.parse(
        TrainConfig, config_path=config_path, args=[f"--{k}={v}" for k, v in options.items()]
    )


def assert_resumes_exactly(
    make_env: Callable[[], Any],
    n_actions: int,
    seed: int = 5,
    other_seed: int = 99,
    split: int = 20,
    action_seed: int = 0,
    extra_check: Callable[[Any, Any], None] | None = None,
) -> int:
    """Step env A for `split` seeded uniform actions, copy its `get_state()` through JSON into env
    B (reset with `other_seed`), then step both with the remaining actions: identical
    observations, rewards and end flags, and identical reset observations after each episode end.
    `extra_check(a, b)` runs after the copy and after every reset. Returns the number of resets."""
    import numpy as np

    env_a, env_b = make_env(), make_env()
    env_a.reset(seed=seed)
    env_b.reset(seed=other_seed)
    rng = np.random.default_rng(action_seed)
    actions = rng.uniform(-1, 1, size=(n_actions, env_a.action_space.shape[0]))
    for a in actions[:split]:
        env_a.step(a)
    env_b.set_state(json.loads(json.dumps(env_a.get_state())))
    if extra_check is not None:
        extra_check(env_a, env_b)
    resets = 0
    for a in actions[split:]:
        out_a, out_b = env_a.step(a), env_b.step(a)
        assert np.array_equal(out_a[0], out_b[0]) and out_a[1:4] == out_b[1:4]
        if out_a[2] or out_a[3]:
            resets += 1
            assert np.array_equal(env_a.reset()[0], env_b.reset()[0])
            if extra_check is not None:
                extra_check(env_a, env_b)
    return resets


def assert_lerobot_env_config(task, noise: float) -> None:
    """The task's LeRobot `EnvConfig` (type, gym id, fps, noise passed to the env, features) and its
    gym id: the first observation is the raw env's at the training options, and a step reports
    `is_success`."""
    import gymnasium as gym
    import numpy as np
    from lerobot.envs.configs import EnvConfig

    from lerobot_drail.tasks import lerobot_envs  # noqa: F401  (registers the gym ids)

    cfg = EnvConfig.get_choice_class(task.env_type)()
    assert (cfg.type, cfg.gym_id, cfg.fps) == (task.env_type, task.gym_id, task.fps)
    assert cfg.gym_kwargs["noise"] == noise
    assert cfg.features["agent_pos"].shape == (task.obs_dim,)
    assert cfg.features["action"].shape == (task.action_dim,)
    assert cfg.features_map["agent_pos"] == "observation.state"
    env = gym.make(task.gym_id, render_mode=None)
    obs, _ = env.reset(seed=2, options={"lerobot_new_rollout": True})
    raw, _ = task.make_env(**{**task.train_options, "noise": noise}).reset(seed=2)
    np.testing.assert_array_equal(obs["agent_pos"], raw)
    assert env.unwrapped.noise == noise
    assert env.get_wrapper_attr("_max_episode_steps") == task.horizon
    obs, _, _, _, info = env.step(np.zeros(task.action_dim, dtype=np.float32))
    assert "is_success" in info and obs["agent_pos"].shape == (task.obs_dim,)
    env.close()
