import pytest
import torch
import torch.nn.functional as F
from lerobot.rewards.factory import get_reward_model_class, make_reward_model

from lerobot_drail.blocks.diffusion import denoising_loss
from lerobot_drail.rewards.drail.configuration_drail import DrailConfig
from lerobot_drail.rewards.drail.modeling_drail import DrailRewardModel


def make_drail(obs_dim=6, action_dim=2, **kwargs) -> DrailRewardModel:
    cfg = DrailConfig(**kwargs)
    cfg.set_dims(obs_dim, action_dim)
    return make_reward_model(cfg)


def test_registered_with_lerobot():
    assert get_reward_model_class("drail") is DrailRewardModel
    model = make_drail()
    assert isinstance(model, DrailRewardModel)
    assert model.denoiser.hidden[0].in_features == 6 + 2 + 10  # |s| + |a| + |c|
    assert model.denoiser.out.out_features == 8  # noise over |s| + |a|
    assert len(model.denoiser.time_embeddings) == 3


def test_logit_is_loss_difference_with_independent_evaluations():
    torch.manual_seed(0)
    model = make_drail(hidden_dims=[32, 32])
    obs, act = torch.randn(8, 6), torch.randn(8, 2)
    torch.manual_seed(1)
    logits = model.logits_normalized(obs, act)
    # The same computation by hand: L+ and L- are separate evaluations, each with its own
    # antithetic timesteps, then one noise draw for the stacked batch.
    torch.manual_seed(1)
    t_plus = model.schedule.antithetic_timesteps(8)
    t_minus = model.schedule.antithetic_timesteps(8)
    x0 = torch.cat([obs, act], -1)
    noise = torch.randn(16, 8)
    ones = torch.ones(8, 10)
    l_plus = denoising_loss(model.denoiser, model.schedule, x0, ones, t=t_plus, noise=noise[:8])
    l_minus = denoising_loss(model.denoiser, model.schedule, x0, 0 * ones, t=t_minus, noise=noise[8:])
    assert torch.allclose(logits, l_minus - l_plus, atol=1e-6)
    assert torch.equal(t_plus[4:], 999 - t_plus[:4])
    assert not torch.equal(t_plus, t_minus)
    # D = sigmoid(L- - L+) = e^-L+ / (e^-L+ + e^-L-), and the reward log D - log(1-D) = logit.
    d = torch.exp(-l_plus) / (torch.exp(-l_plus) + torch.exp(-l_minus))
    assert torch.allclose(torch.sigmoid(logits), d, atol=1e-6)
    assert torch.allclose(torch.log(d) - torch.log1p(-d), logits, atol=1e-4)


def test_label_vectors_reach_the_first_layer():
    torch.manual_seed(0)
    model = make_drail(hidden_dims=[16])
    seen = []
    model.denoiser.hidden[0].register_forward_hook(lambda mod, inp, out: seen.append(inp[0].detach()))
    model.logits_normalized(torch.randn(4, 6), torch.randn(4, 2))
    first_layer_input = seen[0]
    assert first_layer_input.shape == (8, 18)
    assert torch.all(first_layer_input[:4, 8:] == 1.0)  # c+ = all ones
    assert torch.all(first_layer_input[4:, 8:] == 0.0)  # c- = all zeros


def test_discriminator_loss_is_bce():
    torch.manual_seed(0)
    model = make_drail(hidden_dims=[16])
    e_obs, e_act, a_obs, a_act = torch.randn(4, 6), torch.randn(4, 2), torch.randn(4, 6), torch.randn(4, 2)
    torch.manual_seed(3)
    loss, stats = model.discriminator_loss_normalized(e_obs, e_act, a_obs, a_act)
    torch.manual_seed(3)
    logits = model.logits_normalized(torch.cat([e_obs, a_obs]), torch.cat([e_act, a_act]), n_evaluations=2)
    d = torch.sigmoid(logits)
    expected = F.binary_cross_entropy(d[:4], torch.ones(4)) + F.binary_cross_entropy(d[4:], torch.zeros(4))
    assert loss.item() == pytest.approx(expected.item(), rel=1e-5)
    assert stats["d_expert"] == pytest.approx(d[:4].mean().item(), rel=1e-5)


def test_predict_reward_normalizes_raw_observations_and_offsets():
    torch.manual_seed(0)
    model = make_drail(hidden_dims=[16], reward_offset=20.0)
    model.obs_normalizer.update(torch.randn(100, 6) * 5 + 3)
    obs, act = torch.randn(6, 6) * 5 + 3, torch.randn(6, 2)
    torch.manual_seed(5)
    reward = model.predict_reward({"observation.state": obs, "action": act})
    torch.manual_seed(5)
    expected = model.logits_normalized(model.obs_normalizer.normalize(obs), act) + 20.0
    assert reward.shape == (6,)
    assert torch.allclose(reward, expected)


def test_lerobot_07_reward_interface():
    """0.7's entry points: `predict_reward` for rewards, `compute_reward` is LeRobot's removed
    stub, and `lerobot-train` is told the model is not trainable on a dataset alone."""
    model = make_drail(hidden_dims=[16])
    assert model.is_trainable is False
    with pytest.raises(NotImplementedError, match="removed"):
        model.compute_reward({"observation.state": torch.zeros(2, 6), "action": torch.zeros(2, 2)})


def test_state_only_ignores_actions():
    model = make_drail(hidden_dims=[16], state_only=True)
    assert model.denoiser.hidden[0].in_features == 6 + 10
    torch.manual_seed(0)
    a = model.logits_normalized(torch.ones(4, 6), torch.zeros(4, 2))
    torch.manual_seed(0)
    b = model.logits_normalized(torch.ones(4, 6), torch.ones(4, 2) * 7)
    assert torch.equal(a, b)


def test_odd_batches_are_padded():
    model = make_drail(hidden_dims=[16])
    assert model.logits_normalized(torch.randn(5, 6), torch.randn(5, 2)).shape == (5,)


def test_save_load_round_trip(tmp_path):
    torch.manual_seed(0)
    model = make_drail(hidden_dims=[32, 32], learning_rate=3e-4)
    model.obs_normalizer.update(torch.randn(50, 6))
    model.save_pretrained(tmp_path)
    assert (tmp_path / "model.safetensors").exists() and (tmp_path / "config.json").exists()
    loaded = DrailRewardModel.from_pretrained(tmp_path, strict=True)
    assert loaded.config.hidden_dims == [32, 32] and loaded.config.learning_rate == 3e-4
    for (k, v), (k2, v2) in zip(model.state_dict().items(), loaded.state_dict().items(), strict=True):
        assert k == k2 and torch.equal(v, v2)
    batch = {"observation.state": torch.randn(4, 6), "action": torch.randn(4, 2)}
    torch.manual_seed(9)
    r1 = model.predict_reward(batch)
    torch.manual_seed(9)
    r2 = loaded.predict_reward(batch)
    assert torch.equal(r1, r2)


def test_discriminator_separates_expert_from_random_policy(maze_task, maze_dataset):
    """700 steps on Maze expert vs random-policy data: D(expert) > D(random). (The classifier
    first learns to denoise at all; the labels start to separate after about 400 steps.)"""
    from factories import expert_and_random_maze_data

    torch.manual_seed(0)
    expert_obs, expert_actions, agent_obs, agent_act = expert_and_random_maze_data(maze_task, maze_dataset)

    model = make_drail()
    model.obs_normalizer.update(torch.cat([expert_obs, agent_obs]))
    e_obs, a_obs = model.normalize_obs(expert_obs), model.normalize_obs(agent_obs)
    optimizer = model.make_optimizer()
    for _ in range(700):
        ie, ia = torch.randint(len(e_obs), (128,)), torch.randint(len(a_obs), (128,))
        loss, stats = model.discriminator_loss_normalized(
            e_obs[ie], expert_actions[ie], a_obs[ia], agent_act[ia]
        )
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    with torch.no_grad():
        d_expert = torch.sigmoid(model.logits_normalized(e_obs[:1000], expert_actions[:1000])).mean().item()
        d_agent = torch.sigmoid(model.logits_normalized(a_obs[:1000], agent_act[:1000])).mean().item()
    assert d_expert > 0.6 and d_agent < 0.45, (d_expert, d_agent)
