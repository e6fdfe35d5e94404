"""The Sine toy task: sampler, expert, action independence, dataset round trip."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lerobot_drail.tasks import get_task
from lerobot_drail.tasks.sine import INTERVALS, SineEnv, SineExpert, in_expert_intervals, target_action


def states(env: SineEnv, n: int, seed: int, actions: np.ndarray | None = None) -> np.ndarray:
    obs, _ = env.reset(seed=seed)
    out = [obs[0]]
    for t in range(n - 1):
        action = np.zeros(1, dtype=np.float32) if actions is None else actions[t]
        obs, _, terminated, truncated, _ = env.step(action)
        assert not terminated
        if truncated:
            obs, _ = env.reset()
        out.append(obs[0])
    return np.asarray(out, dtype=np.float64)


def test_spec():
    task = get_task("sine")
    assert (task.obs_dim, task.action_dim, task.horizon) == (1, 1, 100)
    assert task.success_metric is False
    assert task.default_episodes * task.horizon == 2000  # the paper's 2000 expert pairs
    assert task.record_options == {"expert_intervals": True}
    assert task.train_options == {"expert_intervals": False}
    assert len(INTERVALS) == 10 and INTERVALS[0] == (0.0, 0.5) and INTERVALS[-1] == (9.0, 9.5)


def test_sampler_ranges():
    full = states(SineEnv(expert_intervals=False), 5000, seed=0)
    assert full.min() >= 0.0 and full.max() <= 10.0
    assert full.min() < 0.05 and full.max() > 9.95
    # Uniform on [0, 10]: half the states fall in the gaps between the expert intervals.
    assert 0.45 < in_expert_intervals(full).mean() < 0.55
    assert np.histogram(full, bins=10, range=(0, 10))[0].min() > 400
    restricted = states(SineEnv(expert_intervals=True), 5000, seed=0)
    assert in_expert_intervals(restricted).all()
    counts = np.histogram(restricted, bins=[x for iv in INTERVALS for x in iv])[0][::2]
    assert counts.min() > 400  # every interval is visited
    assert not in_expert_intervals(np.array([0.75, 5.6, 9.7, 10.0])).any()


def test_state_does_not_depend_on_the_action():
    rng = np.random.default_rng(0)
    a = states(SineEnv(), 300, seed=7, actions=rng.uniform(-1.5, 1.5, size=(300, 1)).astype(np.float32))
    b = states(SineEnv(), 300, seed=7, actions=np.full((300, 1), 1.5, dtype=np.float32))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, states(SineEnv(), 300, seed=8))


def test_episode_and_reward():
    env = SineEnv()
    obs, info = env.reset(seed=1)
    assert obs.shape == (1,) and obs.dtype == np.float32 and info["is_success"] is False
    target = float(target_action(obs[0]))
    _, reward, terminated, truncated, info = env.step(np.array([target + 0.5], dtype=np.float32))
    assert reward == pytest.approx(-0.25, abs=1e-5) and not terminated and not truncated
    assert info["is_success"] is False
    for t in range(2, 101):
        _, _, terminated, truncated, _ = env.step(np.zeros(1, dtype=np.float32))
        assert not terminated and truncated == (t == 100)
    # exact resume: the saved state continues identically
    env.reset(seed=3)
    saved = env.get_state()
    first = [env.step(np.zeros(1, dtype=np.float32))[0][0] for _ in range(5)]
    env.set_state(saved)
    assert [env.step(np.zeros(1, dtype=np.float32))[0][0] for _ in range(5)] == first


def test_expert():
    expert = SineExpert(seed=0)
    s = np.linspace(0, 10, 2001, dtype=np.float32)
    actions = np.concatenate([expert.act(np.array([x])) for x in s])
    noise = actions - np.sin(2 * np.pi * 0.1 * s)
    assert abs(noise.mean()) < 0.01 and 0.045 < noise.std() < 0.055
    assert np.array_equal(SineExpert(action_noise=0.0).act(np.array([2.5], dtype=np.float32)), [1.0])


def test_dataset_round_trip(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_drail.data.load import load_expert_transitions
    from lerobot_drail.data.record import record_expert_dataset

    task = get_task("sine")
    root = tmp_path / "sine_expert"
    summary = record_expert_dataset(task, root, repo_id="test/sine_expert", n_episodes=3, seed=0)
    assert summary.n_episodes == 3 and summary.n_frames == 300 and summary.attempts == 3
    data = load_expert_transitions(root, task=task, trim_at_success=False)
    assert data.obs.shape == (300, 1) and data.actions.shape == (300, 1) and data.n_episodes == 3
    s, a = data.obs[:, 0].numpy(), data.actions[:, 0].numpy()
    assert in_expert_intervals(s).all()  # the expert data covers the ten intervals only
    assert np.abs(a - np.sin(2 * np.pi * 0.1 * s)).max() < 0.3  # 6 sigma of N(0, 0.05^2)

    ds = LeRobotDataset("test/sine_expert", root=root)
    assert ds.num_frames == 300
    assert torch.equal(torch.as_tensor(ds[42]["observation.state"]).reshape(1), data.obs[42])
    assert not bool(ds[42]["next.success"])
    card = (root / "README.md").read_text()
    assert "Sine" in card and "N(0, 0.05^2)" in card and "[9, 9.5]" in card
    # no success: trimming at success finds nothing, which is why training uses the data as recorded
    with pytest.raises(ValueError, match="no episode ever reaches next.success"):
        load_expert_transitions(root, task=task)


@pytest.mark.parametrize("method", ["drail", "gail"])
def test_configs_train_and_the_reward_map_api(tmp_path, method):
    """configs/sine/<method>.yaml trains on a Sine dataset (no success trimming) and the saved
    discriminator evaluates D(s, a) on a grid through the public API."""
    from factories import parse_train_config
    from lerobot.rewards.factory import get_reward_model_class

    from lerobot_drail.data.record import record_expert_dataset
    from lerobot_drail.training.online import train

    root = tmp_path / "sine_expert"
    record_expert_dataset(get_task("sine"), root, repo_id="test/sine_expert", n_episodes=3, seed=0)
    overrides = {
        "dataset.root": root,
        "output_dir": tmp_path / "run",
        "total_env_steps": 2 * 8 * 32,
        "ppo.n_envs": 8,
        "ppo.n_steps": 32,
        "ppo.n_minibatches": 4,
        "ppo.n_epochs": 1,
        "reward_model.hidden_dims": "[32,32]",
        "reward_model.batch_size": 32,
        "eval.n_episodes": 2,
        "eval.n_envs": 2,
        "eval.every_env_steps": 0,
        "progress": "false",
    }
    cfg = parse_train_config(f"configs/sine/{method}.yaml", overrides)
    assert cfg.task == "sine" and cfg.reward_model.type == method and cfg.reward_model.normalize_reward
    if method == "drail":
        assert cfg.reward_model.label_dim == 1
    result = train(cfg)
    folder = result.checkpoint / "reward_model"
    model = get_reward_model_class(method).from_pretrained(folder).eval()
    s, a = np.meshgrid(np.linspace(0, 10, 11), np.linspace(-1.5, 1.5, 7))
    batch = {
        "observation.state": torch.as_tensor(s.reshape(-1, 1), dtype=torch.float32),
        "action": torch.as_tensor(a.reshape(-1, 1), dtype=torch.float32),
    }
    d = torch.sigmoid(model.predict_reward(batch) - model.config.reward_offset)
    assert d.shape == (77,) and torch.isfinite(d).all() and ((d > 0) & (d < 1)).all()
    # the saved discriminator carries the running state statistics of [0, 10]
    assert 3.0 < float(model.obs_normalizer.mean[0]) < 7.0
