import math

import pytest
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.factory import get_policy_class

from lerobot_drail.policies.ppo.configuration_ppo import PPOConfig
from lerobot_drail.policies.ppo.modeling_ppo import PPOPolicy
from lerobot_drail.training.config import PPOHyperparameters
from lerobot_drail.training.ppo import compute_gae, ppo_loss


def make_policy(obs_dim=6, action_dim=2, **kwargs) -> PPOPolicy:
    cfg = PPOConfig(
        input_features={"observation.state": PolicyFeature(FeatureType.STATE, (obs_dim,))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (action_dim,))},
        **kwargs,
    )
    return PPOPolicy(cfg)


def test_gae_hand_computed():
    rewards = torch.tensor([[1.0], [2.0], [3.0]])
    values = torch.tensor([[0.5], [0.5], [0.5]])
    done = torch.tensor([[0.0], [1.0], [0.0]])
    bootstrap = torch.zeros(3, 1)
    adv, ret = compute_gae(rewards, values, done, bootstrap, torch.tensor([1.0]), gamma=0.9, gae_lambda=0.8)
    # t=2: 3 + 0.9*1.0 - 0.5 = 3.4; t=1 (episode ends): 2 - 0.5 = 1.5; t=0: 1 + 0.45 - 0.5 + 0.72*1.5 = 2.03
    assert torch.allclose(adv[:, 0], torch.tensor([2.03, 1.5, 3.4]))
    assert torch.allclose(ret[:, 0], torch.tensor([2.53, 2.0, 3.9]))


def test_gae_bootstraps_through_truncation():
    rewards = torch.tensor([[1.0], [2.0], [3.0]])
    values = torch.tensor([[0.5], [0.5], [0.5]])
    done = torch.tensor([[0.0], [1.0], [0.0]])
    bootstrap = torch.tensor([[0.0], [2.0], [0.0]])  # step 1 was truncated with V(s_final) = 2
    adv, _ = compute_gae(rewards, values, done, bootstrap, torch.tensor([1.0]), gamma=0.9, gae_lambda=0.8)
    # t=1: 2 + 0.9*2 - 0.5 = 3.3; t=0: 0.95 + 0.72*3.3 = 3.326
    assert torch.allclose(adv[:, 0], torch.tensor([3.326, 3.3, 3.4]))


def test_gae_equals_the_stepwise_recursion_exactly():
    g = torch.Generator().manual_seed(0)
    T, N, gamma, lam = 64, 8, 0.99, 0.95
    rewards, values = torch.randn(T, N, generator=g), torch.randn(T, N, generator=g) * 5
    done = (torch.rand(T, N, generator=g) < 0.1).float()
    bootstrap = torch.randn(T, N, generator=g) * done * (torch.rand(T, N, generator=g) < 0.5)
    last_value = torch.randn(N, generator=g)
    expected, gae = torch.zeros(T, N), torch.zeros(N)
    for t in reversed(range(T)):
        next_value = last_value if t == T - 1 else values[t + 1]
        not_done = 1.0 - done[t]
        delta = rewards[t] + gamma * bootstrap[t] + gamma * next_value * not_done - values[t]
        gae = delta + gamma * lam * not_done * gae
        expected[t] = gae
    adv, ret = compute_gae(rewards, values, done, bootstrap, last_value, gamma, lam)
    assert torch.equal(adv, expected) and torch.equal(ret, expected + values)


def test_ppo_loss_matches_reference():
    torch.manual_seed(0)
    policy = make_policy(init_log_std=-0.5)
    hp = PPOHyperparameters(clip_range=0.2, value_coef=0.5, entropy_coef=0.01)
    obs, actions = torch.randn(16, 6), torch.randn(16, 2)
    with torch.no_grad():
        mean, values = policy.forward_normalized(obs)
    dist = torch.distributions.Normal(mean, torch.exp(policy.log_std.detach()))
    new_lp = dist.log_prob(actions).sum(-1)
    old_lp = new_lp + torch.linspace(-0.5, 0.5, 16)  # ratios both inside and outside the clip range
    old_values = values + torch.linspace(-0.4, 0.4, 16)
    advantages, returns = torch.randn(16), torch.randn(16)
    loss, stats = ppo_loss(policy, obs, actions, old_lp, old_values, advantages, returns, hp)

    ratio = torch.exp(new_lp - old_lp)
    surrogate = torch.min(ratio * advantages, ratio.clamp(0.8, 1.2) * advantages)
    v_clipped = old_values + (values - old_values).clamp(-0.2, 0.2)
    value_loss = 0.5 * torch.max((values - returns) ** 2, (v_clipped - returns) ** 2).mean()
    entropy = dist.entropy().sum(-1).mean()
    expected = -surrogate.mean() + 0.5 * value_loss - 0.01 * entropy
    assert loss.item() == pytest.approx(expected.item(), abs=1e-6)
    assert stats["value_loss"].item() == pytest.approx(value_loss.item(), rel=1e-5)
    assert policy.entropy().item() == pytest.approx(entropy.item(), rel=1e-6)


def test_policy_init_and_registration():
    assert get_policy_class("ppo") is PPOPolicy
    policy = make_policy()
    assert torch.all(policy.log_std == 0)
    w = policy.action_head.weight.detach()
    assert torch.allclose(w @ w.T, torch.eye(2), atol=1e-5)  # orthogonal, gain 1
    first = policy.trunks.weights[0][0].detach().T  # actor trunk, first layer (64 x 6)
    assert torch.allclose(first.T @ first, 2.0 * torch.eye(6), atol=1e-4)  # gain sqrt(2)


def test_saved_policy_acts_exactly_as_trained(tmp_path):
    torch.manual_seed(0)
    policy = make_policy(stochastic_eval=False)
    policy.obs_normalizer.update(torch.randn(500, 6) * 3 + 1)
    policy.save_pretrained(tmp_path)
    loaded = PPOPolicy.from_pretrained(tmp_path, strict=True)
    obs = torch.randn(8, 6) * 3 + 1
    assert torch.equal(
        policy.select_action({"observation.state": obs}), loaded.select_action({"observation.state": obs})
    )
    assert torch.equal(loaded.obs_normalizer.mean, policy.obs_normalizer.mean)
    expected_mean, _ = policy.forward_normalized(policy.obs_normalizer.normalize(obs))
    assert torch.allclose(loaded.select_action({"observation.state": obs}), expected_mean)


def test_stochastic_select_action_samples_around_the_mean():
    torch.manual_seed(0)
    policy = make_policy(init_log_std=math.log(0.1))
    obs = torch.zeros(4000, 6)
    actions = policy.select_action({"observation.state": obs})
    mean, _ = policy.forward_normalized(policy.obs_normalizer.normalize(obs))
    assert (actions - mean).std().item() == pytest.approx(0.1, rel=0.05)


def test_bad_config_is_rejected():
    with pytest.raises(ValueError):
        make_policy(hidden_dims=[])
    with pytest.raises(ValueError):
        PPOHyperparameters(n_envs=3, n_steps=5, n_minibatches=4)


def _random_rollout(policy: PPOPolicy, n_steps: int = 16, n_envs: int = 4):
    from lerobot_drail.training.rollout import Rollout

    rollout = Rollout.allocate(n_steps, n_envs, 6, 2)
    rollout.obs.normal_()
    with torch.no_grad():
        mean, values = policy.forward_normalized(rollout.flat("obs"))
        actions = mean + torch.randn_like(mean) * policy.log_std.exp()
        rollout.actions.copy_(actions.view(n_steps, n_envs, 2))
        rollout.log_probs.copy_(policy.log_prob(mean, actions).view(n_steps, n_envs))
        rollout.values.copy_(values.view(n_steps, n_envs))
    rollout.rewards.normal_()
    return rollout


@pytest.mark.parametrize(("target_kl", "expected_epochs"), [(None, 4), (1e-12, 1)])
def test_target_kl_stops_the_update_early(target_kl, expected_epochs):
    from lerobot_drail.training.ppo import ppo_update

    torch.manual_seed(0)
    policy = make_policy()
    hp = PPOHyperparameters(n_envs=4, n_steps=16, n_epochs=4, n_minibatches=2, target_kl=target_kl)
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-2)
    stats = ppo_update(policy, optimizer, _random_rollout(policy), hp)
    assert stats["epochs"] == expected_epochs
    assert stats["minibatch_kl"] > 0
    with pytest.raises(ValueError, match="target_kl"):
        PPOHyperparameters(target_kl=0.0)
