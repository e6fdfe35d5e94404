"""The baselines: DiffAIL, GAIL, GAIL-GP, WAIL reward models; BC and MLP diffusion policies;
the DDPM sampler; offline training (losses by hand, learning on Maze, save/load, resume)."""

import json
import math
import shutil

import factories
import pytest
import torch
import torch.nn.functional as F
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.factory import get_policy_class
from lerobot.rewards.factory import get_reward_model_class, make_reward_model
from safetensors.torch import load_file
from torch import nn

from lerobot_drail.blocks.diffusion import (
    DiffusionSchedule,
    GaussianEpsilonOracle,
    ddpm_sample,
    denoising_loss,
    respaced_timesteps,
)
from lerobot_drail.data.load import load_expert_transitions
from lerobot_drail.policies.bc.configuration_bc import BCConfig
from lerobot_drail.policies.bc.modeling_bc import BCPolicy
from lerobot_drail.policies.diffusion_mlp.configuration_diffusion_mlp import DiffusionMLPConfig
from lerobot_drail.policies.diffusion_mlp.modeling_diffusion_mlp import DiffusionMLPPolicy
from lerobot_drail.policies.ppo.configuration_ppo import PPOConfig
from lerobot_drail.rewards.diffail.configuration_diffail import DiffAILConfig
from lerobot_drail.rewards.diffail.modeling_diffail import DiffAILRewardModel, exp_neg_logit
from lerobot_drail.rewards.gail.configuration_gail import GAILConfig, GAILGPConfig
from lerobot_drail.rewards.gail.modeling_gail import GAILGPRewardModel, GAILRewardModel
from lerobot_drail.rewards.wail.configuration_wail import WAILConfig
from lerobot_drail.rewards.wail.modeling_wail import WAILRewardModel
from lerobot_drail.runs.checkpoint import load_policy
from lerobot_drail.runs.evaluation import evaluate_policy
from lerobot_drail.training.config import TrainConfig
from lerobot_drail.training.offline import train_offline


def make_rm(config_cls, obs_dim=6, action_dim=2, **kwargs):
    cfg = config_cls(**kwargs)
    cfg.set_dims(obs_dim, action_dim)
    return make_reward_model(cfg)


def linear_net(weight, bias=0.0) -> nn.Linear:
    net = nn.Linear(len(weight), 1)
    with torch.no_grad():
        net.weight.copy_(torch.tensor([weight]))
        net.bias.fill_(bias)
    return net


# --- registration ------------------------------------------------------------------------------


def test_registered_with_lerobot():
    assert get_reward_model_class("diffail") is DiffAILRewardModel
    assert get_reward_model_class("gail") is GAILRewardModel
    assert get_reward_model_class("gail_gp") is GAILGPRewardModel
    assert get_reward_model_class("wail") is WAILRewardModel
    assert get_policy_class("bc") is BCPolicy
    assert get_policy_class("diffusion_mlp") is DiffusionMLPPolicy
    gail, gail_gp = make_rm(GAILConfig), make_rm(GAILGPConfig)
    assert type(gail) is GAILRewardModel and gail.config.gradient_penalty == 0.0
    assert type(gail_gp) is GAILGPRewardModel and gail_gp.config.gradient_penalty == 1.0
    assert gail.net[0].in_features == 8 and gail.config.hidden_dims == [64, 64]
    wail = make_rm(WAILConfig)
    assert isinstance(wail.make_optimizer(), torch.optim.RMSprop)
    diffail = make_rm(DiffAILConfig)
    assert diffail.denoiser.hidden[0].in_features == 8  # |s| + |a|, no label input
    assert diffail.denoiser.out.out_features == 8
    assert make_rm(GAILConfig, state_only=True).net[0].in_features == 6


# --- losses on hand-computed cases ---------------------------------------------------------------


def test_gail_bce_on_given_logits():
    model = make_rm(GAILConfig)
    # f(x) = x[0]: the logits are the first input column.
    model.net = linear_net([1.0] + [0.0] * 7)
    e_obs = torch.zeros(2, 6)
    e_obs[:, 0] = torch.tensor([2.0, -1.0])
    a_obs = torch.zeros(2, 6)
    a_obs[:, 0] = torch.tensor([0.5, 3.0])
    act = torch.zeros(2, 2)
    loss, stats = model.discriminator_loss_normalized(e_obs, act, a_obs, act)
    expert = (math.log1p(math.exp(-2.0)) + math.log1p(math.exp(1.0))) / 2
    agent = (math.log1p(math.exp(0.5)) + math.log1p(math.exp(3.0))) / 2
    assert loss.item() == pytest.approx(expert + agent, rel=1e-6)
    assert stats["d_expert"] == pytest.approx((1 / (1 + math.exp(-2)) + 1 / (1 + math.exp(1))) / 2, rel=1e-6)
    # The reward is the logit log D - log(1 - D) (+ offset).
    assert torch.allclose(model.reward_normalized(e_obs, act), torch.tensor([2.0, -1.0]))


def test_gradient_penalty_of_a_linear_discriminator():
    """f(x) = w.x + b has grad_x f = w everywhere, so the penalty is (||w|| - 1)^2 for any
    interpolation, and its gradient w.r.t. w is 2 (||w|| - 1) w / ||w||."""
    torch.manual_seed(0)
    model = make_rm(GAILGPConfig)
    w = [3.0, 4.0] + [0.0] * 6  # ||w|| = 5
    model.net = linear_net(w, bias=0.3)
    e_obs, e_act, a_obs, a_act = torch.randn(4, 6), torch.randn(4, 2), torch.randn(4, 6), torch.randn(4, 2)
    penalty = model.gradient_penalty_loss(torch.cat([e_obs, e_act], -1), torch.cat([a_obs, a_act], -1))
    assert penalty.item() == pytest.approx(16.0, rel=1e-6)
    (grad_w,) = torch.autograd.grad(penalty, model.net.weight)
    assert torch.allclose(grad_w[0], torch.tensor([4.8, 6.4] + [0.0] * 6), atol=1e-5)

    loss, stats = model.discriminator_loss_normalized(e_obs, e_act, a_obs, a_act)
    logits_e = torch.cat([e_obs, e_act], -1) @ torch.tensor(w) + 0.3
    logits_a = torch.cat([a_obs, a_act], -1) @ torch.tensor(w) + 0.3
    bce = F.softplus(-logits_e).mean() + F.softplus(logits_a).mean()
    assert loss.item() == pytest.approx(bce.item() + 16.0, rel=1e-5)
    assert stats["grad_penalty"] == pytest.approx(16.0, rel=1e-6)
    # Plain GAIL adds nothing.
    plain = make_rm(GAILConfig)
    plain.net = linear_net(w, bias=0.3)
    assert plain.discriminator_loss_normalized(e_obs, e_act, a_obs, a_act)[0].item() == pytest.approx(
        bce.item(), rel=1e-5
    )


def test_gradient_penalty_state_only_uses_the_state():
    model = make_rm(GAILGPConfig, state_only=True)
    model.net = linear_net([0.6, 0.8, 0.0, 0.0, 0.0, 0.0])  # ||w|| = 1 -> no penalty
    penalty = model.gradient_penalty_loss(torch.randn(5, 6), torch.randn(5, 6))
    assert penalty.item() == pytest.approx(0.0, abs=1e-10)


def test_wail_loss_with_transport_regulariser():
    model = make_rm(WAILConfig, epsilon=0.5)
    model.net = linear_net([1.0] + [0.0] * 7)  # D(x) = x[0]
    x_e = torch.tensor([[2.0] + [0.0] * 7, [1.0] + [0.0] * 7])
    x_a = torch.tensor([[0.0] * 8, [1.0, 0.0, 3.0] + [0.0] * 5])
    loss, stats = model.discriminator_loss_normalized(x_e[:, :6], x_e[:, 6:], x_a[:, :6], x_a[:, 6:])
    # -mean D_E + mean D_pi = -1.5 + 0.5; pairs: (D_E - D_pi - ||x_E - x_pi||) = 2 - 0 - 2 = 0 and
    # 1 - 1 - sqrt(0 + 9) = -3, so the regulariser is mean(0, 9) / (4 * 0.5) = 2.25.
    assert loss.item() == pytest.approx(-1.0 + 2.25, rel=1e-6)
    assert stats["transport_reg"] == pytest.approx(2.25, rel=1e-6)
    assert stats["wasserstein"] == pytest.approx(1.0, rel=1e-6)
    no_reg = make_rm(WAILConfig)
    no_reg.net = model.net
    assert no_reg.discriminator_loss_normalized(x_e[:, :6], x_e[:, 6:], x_a[:, :6], x_a[:, 6:])[
        0
    ].item() == pytest.approx(-1.0)
    # The reward is D itself plus the offset.
    offset = make_rm(WAILConfig, reward_offset=20.0)
    offset.net = model.net
    assert torch.allclose(offset.reward_normalized(x_e[:, :6], x_e[:, 6:]), torch.tensor([22.0, 21.0]))


def test_diffail_logit_is_log_odds_of_exp_minus_loss():
    losses = torch.tensor([1e-3, 0.1, 0.7, 2.0, 10.0], dtype=torch.float64)
    d = torch.exp(-losses)
    assert torch.allclose(exp_neg_logit(losses), torch.log(d) - torch.log(1 - d), rtol=1e-9)
    # BCE of D: the expert term -log D is exactly L.
    assert torch.allclose(F.softplus(-exp_neg_logit(losses)), losses, rtol=1e-9)
    # Stable at the ends: finite at L = 0 (floored), about -L for large L.
    edge = exp_neg_logit(torch.tensor([0.0, 60.0]))
    assert torch.isfinite(edge).all() and edge[0].item() == pytest.approx(-math.log(1e-6), rel=1e-3)
    assert edge[1].item() == pytest.approx(-60.0, rel=1e-6)


def test_diffail_logits_use_antithetic_unlabelled_losses():
    torch.manual_seed(0)
    model = make_rm(DiffAILConfig, hidden_dims=[32, 32])
    obs, act = torch.randn(8, 6), torch.randn(8, 2)
    torch.manual_seed(1)
    logits = model.logits_normalized(obs, act)
    torch.manual_seed(1)
    t = model.schedule.antithetic_timesteps(8)
    losses = denoising_loss(model.denoiser, model.schedule, torch.cat([obs, act], -1), t=t)
    assert torch.allclose(logits, exp_neg_logit(losses), atol=1e-6)
    assert model.logits_normalized(torch.randn(5, 6), torch.randn(5, 2)).shape == (5,)  # odd batch


# --- learning on Maze ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def expert_and_random(maze_task, maze_dataset):
    return factories.expert_and_random_maze_data(maze_task, maze_dataset)


@pytest.mark.parametrize(
    ("config_cls", "kwargs", "steps", "d_margin"),
    [
        (GAILConfig, {}, 300, 0.25),
        (GAILGPConfig, {}, 300, 0.25),
        (WAILConfig, {"learning_rate": 1e-3}, 300, None),
        # DiffAIL's D = exp(-L) of one noisy diffusion-loss sample stays near 0.5 on expert data
        # (0.47 against 0.29 for random actions on the Maze demonstrations), so its margin is smaller.
        (DiffAILConfig, {}, 800, 0.15),
    ],
    ids=["gail", "gail_gp", "wail", "diffail"],
)
def test_reward_model_separates_expert_from_random_policy(
    expert_and_random, config_cls, kwargs, steps, d_margin
):
    e_obs_raw, e_act, a_obs_raw, a_act = expert_and_random
    torch.manual_seed(0)
    model = make_rm(config_cls, **kwargs)
    model.obs_normalizer.update(torch.cat([e_obs_raw, a_obs_raw]))
    e_obs, a_obs = model.normalize_obs(e_obs_raw), model.normalize_obs(a_obs_raw)
    optimizer = model.make_optimizer()
    for _ in range(steps):
        ie, ia = torch.randint(len(e_obs), (128,)), torch.randint(len(a_obs), (128,))
        loss, _ = model.discriminator_loss_normalized(e_obs[ie], e_act[ie], a_obs[ia], a_act[ia])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    with torch.no_grad():
        r_expert = model.reward_normalized(e_obs[:1000], e_act[:1000]).mean().item()
        r_agent = model.reward_normalized(a_obs[:1000], a_act[:1000]).mean().item()
    # Rewards are logits (GAIL, DiffAIL) or critic values (WAIL): the expert's must be higher.
    assert r_expert > r_agent + 1.0, (r_expert, r_agent)
    if d_margin is not None:
        with torch.no_grad():
            d_expert = torch.sigmoid(model.logits_normalized(e_obs[:1000], e_act[:1000])).mean().item()
            d_agent = torch.sigmoid(model.logits_normalized(a_obs[:1000], a_act[:1000])).mean().item()
        assert d_expert > d_agent + d_margin, (d_expert, d_agent)


@pytest.mark.parametrize(
    "config_cls", [GAILConfig, GAILGPConfig, WAILConfig, DiffAILConfig], ids=lambda c: c.__name__
)
def test_reward_model_save_load_round_trip(tmp_path, config_cls):
    torch.manual_seed(0)
    model = make_rm(config_cls, hidden_dims=[16, 16], learning_rate=3e-4)
    model.obs_normalizer.update(torch.randn(50, 6))
    model.save_pretrained(tmp_path)
    loaded = type(model).from_pretrained(tmp_path, strict=True)
    assert type(loaded.config) is config_cls and loaded.config.hidden_dims == [16, 16]
    for (k, v), (k2, v2) in zip(model.state_dict().items(), loaded.state_dict().items(), strict=True):
        assert k == k2 and torch.equal(v, v2)
    batch = {"observation.state": torch.randn(4, 6), "action": torch.randn(4, 2)}
    torch.manual_seed(9)
    r1 = model.predict_reward(batch)
    torch.manual_seed(9)
    assert torch.equal(r1, loaded.predict_reward(batch))


# --- the DDPM sampler ----------------------------------------------------------------------------


def test_ddpm_sampler_recovers_a_gaussian():
    schedule = DiffusionSchedule(1000)
    oracle = GaussianEpsilonOracle(schedule, mu=0.5, sigma=0.2)
    cond = torch.zeros(4000, 1)
    full = ddpm_sample(oracle, schedule, cond, generator=torch.Generator().manual_seed(0))
    assert full.shape == (4000, 2)
    assert full.mean().item() == pytest.approx(0.5, abs=0.01)
    assert full.std().item() == pytest.approx(0.2, rel=0.03)
    # Respacing over all T steps is the full chain; with fewer steps the "fixed small"
    # posterior variance under-disperses a little (about 0.175 instead of 0.2 at 50 steps).
    same = ddpm_sample(
        oracle, schedule, cond, sampling_steps=1000, generator=torch.Generator().manual_seed(0)
    )
    assert torch.equal(full, same)
    strided = ddpm_sample(
        oracle, schedule, cond, sampling_steps=50, generator=torch.Generator().manual_seed(0)
    )
    assert strided.mean().item() == pytest.approx(0.5, abs=0.01)
    assert 0.16 < strided.std().item() < 0.2
    # The "fixed large" variance (beta_k at every step, the last included) of the paper's
    # Diffusion Policy recovers it over the full chain too.
    large = ddpm_sample(oracle, schedule, cond, variance="beta", generator=torch.Generator().manual_seed(0))
    assert large.mean().item() == pytest.approx(0.5, abs=0.01)
    assert large.std().item() == pytest.approx(0.2, rel=0.03)
    assert not torch.equal(large, full)
    with pytest.raises(ValueError, match="variance"):
        ddpm_sample(oracle, schedule, cond, variance="large")


def test_respaced_timesteps():
    assert respaced_timesteps(1000, 1000) == list(range(1000))
    steps = respaced_timesteps(1000, 10)
    assert len(steps) == 10 and steps[0] == 0 and steps[-1] == 999 and steps == sorted(steps)
    with pytest.raises(ValueError):
        respaced_timesteps(1000, 0)


# --- offline policies ----------------------------------------------------------------------------


def offline_config(dataset, output_dir, method, **overrides) -> TrainConfig:
    args = {
        "dataset.root": str(dataset),
        "dataset.repo_id": "test/maze_expert",
        "output_dir": str(output_dir),
        "policy.optimizer_lr": 1e-3,
        "eval.n_episodes": 10,
        "eval.n_envs": 10,
        "progress": "false",
    }
    return factories.parse_train_config(f"configs/maze/{method}.yaml", args | overrides)


class ZeroPolicy:
    def reset(self) -> None:
        pass

    def select_action(self, batch):
        return torch.zeros(batch["observation.state"].shape[0], 2)


def zero_policy_success(maze_task, n_episodes: int = 10) -> float:
    return evaluate_policy(ZeroPolicy(), maze_task, n_episodes=n_episodes, seed=1000, n_envs=10)["overall"][
        "pc_success"
    ]


def metrics(run_dir):
    return [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]


def test_bc_action_std_scaling_regresses_scaled_actions_and_clips_before_rescaling():
    cfg = BCConfig(
        hidden_dims=[8],
        action_std_scaling=True,
        input_features={"observation.state": PolicyFeature(FeatureType.STATE, (6,))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (2,))},
    )
    std = torch.tensor([0.5, 2.0])
    policy = BCPolicy(cfg, dataset_stats={"action": {"mean": torch.zeros(2), "std": std}})
    head = policy.net[-1]
    with torch.no_grad():
        head.weight.zero_()
        head.bias.copy_(torch.tensor([10.0, -0.25]))
    states = {"observation.state": torch.randn(4, 6)}
    # The output is clipped to [-1, 1] in std units, then scaled: 10 -> 1 std, -0.25 -> -0.25 std.
    assert torch.allclose(policy.select_action(states), torch.tensor([[0.5, -0.5]]).expand(4, 2))
    # The loss is on action / std.
    actions = torch.tensor([[1.0, 2.0]]).expand(4, 2)
    loss, _ = policy.forward(states | {"action": actions})
    expected = ((torch.tensor([10.0, -0.25]) - actions[0] / std) ** 2).mean()
    assert torch.isclose(loss, expected, rtol=1e-5)
    # Without dataset statistics (as when loading a checkpoint) the buffer waits for the state dict.
    fresh = BCPolicy(cfg)
    fresh.load_state_dict(policy.state_dict())
    assert torch.equal(fresh.action_std, std)


def test_diffusion_policy_action_std_scaling_denoises_scaled_actions_and_rescales_without_a_clip():
    cfg = DiffusionMLPConfig(
        hidden_dims=[8],
        num_diffusion_steps=20,
        action_std_scaling=True,
        input_features={"observation.state": PolicyFeature(FeatureType.STATE, (6,))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (2,))},
    )
    std = torch.tensor([0.5, 2.0])
    policy = DiffusionMLPPolicy(cfg, dataset_stats={"action": {"mean": torch.zeros(2), "std": std}})
    states = torch.randn(4, 6)
    actions = torch.tensor([[0.3, -1.0]]).expand(4, 2)
    # The loss is the epsilon loss on action / std (same timesteps and noise).
    torch.manual_seed(0)
    loss, _ = policy.forward({"observation.state": states, "action": actions})
    torch.manual_seed(0)
    t = policy.schedule.antithetic_timesteps(4)
    expected = denoising_loss(policy.denoiser, policy.schedule, actions / std, states, t=t).mean()
    assert torch.isclose(loss, expected, rtol=1e-5)
    # Acting multiplies the sample by std, with no clip in std units (unlike BC's).
    with torch.no_grad():
        policy.denoiser.out.weight.zero_()
        policy.denoiser.out.bias.copy_(torch.tensor([-3.0, 3.0]))
    torch.manual_seed(1)
    sample = ddpm_sample(policy.denoiser, policy.schedule, states, variance="beta")
    torch.manual_seed(1)
    acted = policy.select_action({"observation.state": states})
    assert sample.abs().max() > 1.0 and torch.allclose(acted, sample * std)
    # Without dataset statistics (as when loading a checkpoint) the buffer waits for the state dict.
    fresh = DiffusionMLPPolicy(cfg)
    fresh.load_state_dict(policy.state_dict())
    assert torch.equal(fresh.action_std, std)


@pytest.mark.parametrize("policy_type", ["bc", "diffusion_mlp"])
def test_state_normalisation_can_be_turned_off_and_round_trips(policy_type, tmp_path):
    # The original's bc-state-norm off: states reach the network as recorded.
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.configs.types import NormalizationMode
    from lerobot.policies.factory import make_pre_post_processors

    features = {
        "input_features": {"observation.state": PolicyFeature(FeatureType.STATE, (6,))},
        "output_features": {"action": PolicyFeature(FeatureType.ACTION, (2,))},
    }
    stats = {
        "observation.state": {"mean": torch.full((6,), 3.0), "std": torch.full((6,), 2.0)},
        "action": {"mean": torch.zeros(2), "std": torch.ones(2)},
    }
    states = torch.randn(4, 6)
    config_cls = type(PreTrainedConfig.get_choice_class(policy_type)())
    default = config_cls(**features)
    mapping = dict(default.normalization_mapping) | {"STATE": NormalizationMode.IDENTITY}
    raw = config_cls(**features, normalization_mapping=mapping)
    for cfg, expected in ((default, (states - 3.0) / 2.0), (raw, states)):
        pre, _ = make_pre_post_processors(cfg, dataset_stats=stats)
        assert torch.allclose(pre({"observation.state": states})["observation.state"], expected, atol=1e-5)
    raw._save_pretrained(tmp_path)
    assert (
        PreTrainedConfig.from_pretrained(tmp_path).normalization_mapping["STATE"]
        is NormalizationMode.IDENTITY
    )


def test_bc_learns_and_round_trips(maze_task, maze_dataset, tmp_path):
    torch.manual_seed(0)
    result = train_offline(offline_config(maze_dataset, tmp_path / "bc", "bc", epochs=30))
    records = metrics(tmp_path / "bc")
    assert records[-1]["final"] and records[-1]["step"] == records[-2]["step"]
    assert records[-2]["loss"] < 0.7 * records[0]["loss"]
    assert records[-2]["lr"] < records[0]["lr"]  # linear decay
    assert result.final_eval["overall"]["pc_success"] > zero_policy_success(maze_task)

    # The checkpoint loads strictly, with the dataset's state statistics in its preprocessor.
    policy, pre, post, step_dir = load_policy(result.run_dir)
    assert step_dir == result.checkpoint and isinstance(policy, BCPolicy)
    saved = load_file(str(result.checkpoint / "pretrained_model" / "model.safetensors"))
    assert saved.keys() == policy.state_dict().keys()
    # Maze's config scales actions by the dataset's std (the original's action normalisation).
    expert_actions = load_expert_transitions(maze_dataset, trim_at_success=False).actions
    assert torch.allclose(saved["action_std"], expert_actions.std(0, unbiased=False), atol=1e-5)
    normalizer = load_file(
        str(
            next(
                (result.checkpoint / "pretrained_model").glob(
                    "policy_preprocessor_step_*_normalizer_processor.safetensors"
                )
            )
        )
    )
    assert normalizer["observation.state.std"].gt(0.1).all()
    reloaded = evaluate_policy(
        policy, maze_task, n_episodes=10, seed=1000, n_envs=10, preprocessor=pre, postprocessor=post
    )
    assert reloaded["overall"]["pc_success"] == result.final_eval["overall"]["pc_success"]


def test_diffusion_policy_learns_and_round_trips(maze_task, maze_dataset, tmp_path):
    torch.manual_seed(0)
    cfg = offline_config(
        maze_dataset,
        tmp_path / "dp",
        "diffusion_mlp",
        epochs=60,
        **{"policy.sampling_steps": 10, "policy.hidden_dims": "[128,128,128]", "eval.n_episodes": 20},
    )
    result = train_offline(cfg)
    records = metrics(tmp_path / "dp")
    assert records[-2]["loss"] < 0.7 * records[0]["loss"]
    assert result.final_eval["overall"]["pc_success"] > zero_policy_success(maze_task, n_episodes=20)

    policy, pre, post, _ = load_policy(result.checkpoint)
    assert isinstance(policy, DiffusionMLPPolicy) and policy.config.sampling_steps == 10
    again = DiffusionMLPPolicy.from_pretrained(result.checkpoint / "pretrained_model", strict=True)
    batch = pre({"observation.state": torch.randn(5, 6)})
    torch.manual_seed(3)
    a1 = policy.select_action(batch)
    torch.manual_seed(3)
    assert a1.shape == (5, 2) and torch.equal(a1, again.select_action(batch))
    # Maze's sampler as the original's: no clamp in the chain, beta_k noise at every step.
    assert again.config.clip_sample is None and again.config.sampling_variance == "beta"


def test_offline_resume_continues_exactly(maze_dataset, tmp_path):
    overrides = {"epochs": 4, "save_every_epochs": 2, "eval.n_episodes": 2, "eval.n_envs": 2}
    full = train_offline(offline_config(maze_dataset, tmp_path / "full", "bc", **overrides))
    interrupted = tmp_path / "interrupted"
    shutil.copytree(tmp_path / "full", interrupted, symlinks=True)
    ckpts = sorted(p.name for p in (interrupted / "checkpoints").iterdir() if p.name != "last")
    shutil.rmtree(interrupted / "checkpoints" / ckpts[-1])
    (interrupted / "checkpoints" / "last").unlink()
    (interrupted / "checkpoints" / "last").symlink_to(ckpts[0])
    resumed = train_offline(offline_config(maze_dataset, interrupted, "bc", resume="true", **overrides))
    a = load_file(str(full.checkpoint / "pretrained_model" / "model.safetensors"))
    b = load_file(str(resumed.checkpoint / "pretrained_model" / "model.safetensors"))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert [m["epoch"] for m in metrics(interrupted)] == [1, 2, 3, 4, 4]


def test_train_command_dispatches_offline(maze_dataset, tmp_path):
    from lerobot_drail.scripts.train import main

    out = tmp_path / "cli"
    main(
        [
            "--config_path=configs/maze/bc.yaml",
            f"--dataset.root={maze_dataset}",
            f"--output_dir={out}",
            "--epochs=1",
            "--eval.n_episodes=2",
            "--eval.n_envs=2",
            "--progress=false",
        ]
    )
    summary = json.loads(
        (out / "checkpoints" / "last" / "pretrained_model" / "training_summary.json").read_text()
    )
    assert summary["method"] == "bc" and summary["env_steps"] == 0 and summary["epochs"] == 1
    cfg = offline_config(maze_dataset, tmp_path / "ppo", "bc", epochs=1)
    cfg.policy = PPOConfig()
    with pytest.raises(ValueError, match="offline training"):
        train_offline(cfg)


@pytest.mark.parametrize("method", ["gail", "gail_gp", "wail", "diffail"])
def test_reward_model_plugs_into_the_adversarial_trainer(maze_dataset, tmp_path, method):
    from lerobot_drail.training.online import train

    args = {
        "dataset.root": str(maze_dataset),
        "output_dir": str(tmp_path / "run"),
        "total_env_steps": 2 * 8 * 32,
        "ppo.n_envs": 8,
        "ppo.n_steps": 32,
        "ppo.n_minibatches": 4,
        "ppo.n_epochs": 2,
        "reward_model.batch_size": 32,
        "eval.n_episodes": 2,
        "eval.n_envs": 2,
        "eval.every_env_steps": 0,
        "progress": "false",
    }
    cfg = factories.parse_train_config(f"configs/maze/{method}.yaml", args)
    result = train(cfg)
    assert json.loads((result.checkpoint / "reward_model" / "config.json").read_text())["type"] == method
    first = metrics(tmp_path / "run")[0]
    assert {"disc_loss", "d_expert", "d_agent", "policy_loss"} <= set(first)
    assert ("grad_penalty" in first) == (method == "gail_gp")
