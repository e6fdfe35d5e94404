"""The fused PPO minibatch step (`training.fused_ppo`) against autograd's: gradients, whole
updates, optimizer state, and when it is used."""

import copy
import dataclasses

import pytest
import torch
from lerobot.configs.types import FeatureType, PolicyFeature

from lerobot_drail.policies.ppo.configuration_ppo import PPOConfig
from lerobot_drail.policies.ppo.modeling_ppo import PPOPolicy
from lerobot_drail.training import ppo as ppo_module
from lerobot_drail.training.config import PPOHyperparameters
from lerobot_drail.training.fused_ppo import FusedPPOStep, unsupported_reason
from lerobot_drail.training.ppo import ppo_loss, ppo_update
from lerobot_drail.training.rollout import Rollout


def make_policy(obs_dim=6, action_dim=2, seed=0, **kwargs) -> PPOPolicy:
    torch.manual_seed(seed)
    cfg = PPOConfig(
        input_features={"observation.state": PolicyFeature(FeatureType.STATE, (obs_dim,))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (action_dim,))},
        **kwargs,
    )
    return PPOPolicy(cfg)


def minibatch(policy: PPOPolicy, batch: int, seed: int = 1):
    """Inputs of `ppo_loss` with ratios and value changes both inside and outside the clip range."""
    g = torch.Generator().manual_seed(seed)
    obs_dim = policy.trunks.weights[0].shape[1]
    action_dim = policy.log_std.shape[0]
    obs, actions = torch.randn(batch, obs_dim, generator=g), torch.randn(batch, action_dim, generator=g)
    with torch.no_grad():
        mean, values = policy.forward_normalized(obs)
        log_probs = policy.log_prob(mean, actions)
    old_log_probs = log_probs + torch.linspace(-0.6, 0.6, batch)[torch.randperm(batch, generator=g)]
    old_values = values + torch.linspace(-0.5, 0.5, batch)[torch.randperm(batch, generator=g)]
    advantages, returns = torch.randn(batch, generator=g), torch.randn(batch, generator=g)
    return obs, actions, old_log_probs, old_values, advantages, returns


def rollout_for(policy: PPOPolicy, n_steps: int = 16, n_envs: int = 8, seed: int = 2) -> Rollout:
    g = torch.Generator().manual_seed(seed)
    obs_dim, action_dim = policy.trunks.weights[0].shape[1], policy.log_std.shape[0]
    rollout = Rollout.allocate(n_steps, n_envs, obs_dim, action_dim)
    rollout.obs.copy_(torch.randn(rollout.obs.shape, generator=g))
    rollout.rewards.copy_(torch.randn(rollout.rewards.shape, generator=g))
    rollout.done.copy_((torch.rand(rollout.done.shape, generator=g) < 0.1).float())
    with torch.no_grad():
        mean, values = policy.forward_normalized(rollout.flat("obs"))
        actions = mean + torch.randn(mean.shape, generator=g) * policy.log_std.exp()
        rollout.actions.copy_(actions.view(n_steps, n_envs, action_dim))
        rollout.log_probs.copy_(policy.log_prob(mean, actions).view(n_steps, n_envs))
        rollout.values.copy_(values.view(n_steps, n_envs))
    return rollout


GRADIENT_CASES = [
    # (activation, hidden_dims, action_dim, clip_value_loss)
    ("tanh", [64, 64], 2, True),
    ("tanh", [32, 48], 2, False),
    ("relu", [16], 3, True),
    ("relu", [24, 24, 24], 1, False),
    ("tanh", [20, 12], 1, True),
]


@pytest.mark.parametrize(("activation", "hidden_dims", "action_dim", "clip_value_loss"), GRADIENT_CASES)
def test_fused_gradients_equal_autograd(activation, hidden_dims, action_dim, clip_value_loss):
    policy = make_policy(
        action_dim=action_dim, hidden_dims=hidden_dims, activation=activation, init_log_std=-0.3
    )
    hp = PPOHyperparameters(clip_value_loss=clip_value_loss, entropy_coef=0.01, value_coef=0.7)
    batch = 96
    obs, actions, old_lp, old_v, adv, ret = minibatch(policy, batch)
    loss, stats = ppo_loss(policy, obs, actions, old_lp, old_v, adv, ret, hp)
    loss.backward()

    step = FusedPPOStep(policy, torch.optim.Adam(policy.parameters()), hp)
    lp_column, adv_column = step.columns(old_lp, adv, batch)
    step.backward(obs, actions, lp_column, old_v, adv_column, ret)
    gradients = step.gradients()
    for name, p in policy.named_parameters():
        torch.testing.assert_close(gradients[id(p)], p.grad, rtol=1e-5, atol=2e-7, msg=name)
    for key, value in step.stats().items():
        assert value == pytest.approx(stats[key].item(), rel=1e-5, abs=1e-7), key


def _updates(policy, make_optimizer, hp, rollout, fused: bool, n_updates: int = 2):
    policy = copy.deepcopy(policy)
    optimizer = make_optimizer(policy.parameters())
    hp = dataclasses.replace(hp, fused_update=fused)
    torch.manual_seed(3)
    stats = []
    for i in range(n_updates):
        optimizer.param_groups[0]["lr"] *= 1.0 - 0.3 * i  # as the linear decay sets it
        stats.append(ppo_update(policy, optimizer, rollout, hp))
    return policy, optimizer, stats, torch.random.get_rng_state()


OPTIMIZERS = {
    "adam_fused": lambda params: torch.optim.Adam(params, lr=3e-3, eps=1e-12, fused=True),
    "adam": lambda params: torch.optim.Adam(params, lr=3e-3, betas=(0.8, 0.99)),
    "adamw_amsgrad": lambda params: torch.optim.AdamW(params, lr=2e-3, weight_decay=0.05, amsgrad=True),
    "adam_weight_decay": lambda params: torch.optim.Adam(params, lr=2e-3, weight_decay=0.01, fused=True),
}


def assert_close_to_scale(a: torch.Tensor, b: torch.Tensor, rel: float, what: str) -> None:
    """|a - b| within `rel` of a's largest magnitude, elementwise (float rounding of a sum)."""
    scale = a.abs().max().item()
    assert (a - b).abs().max().item() <= rel * scale + 1e-12, (what, (a - b).abs().max().item(), scale)


def assert_same_training(a, b, stat_rtol=1e-4):
    """Parameters, last gradients, optimizer state dicts and statistics equal to float rounding."""
    (pa, oa, sa, rng_a), (pb, ob, sb, rng_b) = a, b
    for (name, x), y in zip(pa.named_parameters(), pb.parameters(), strict=True):
        torch.testing.assert_close(x, y, rtol=0, atol=1e-6, msg=name)
        assert_close_to_scale(x.grad, y.grad, 1e-4, f"{name} grad")
    da, db = oa.state_dict(), ob.state_dict()
    assert da["param_groups"] == db["param_groups"]
    assert da["state"].keys() == db["state"].keys()
    for i, state in da["state"].items():
        assert list(state) == list(db["state"][i])
        for key, value in state.items():
            other = db["state"][i][key]
            assert value.dtype == other.dtype and value.shape == other.shape, (i, key)
            assert_close_to_scale(value, other, 1e-4, f"state {i} {key}")
    assert torch.equal(rng_a, rng_b)  # the same shuffles, nothing more drawn
    for x, y in zip(sa, sb, strict=True):
        assert x.keys() == y.keys()
        for key in x:
            assert x[key] == pytest.approx(y[key], rel=stat_rtol, abs=1e-7), key


@pytest.mark.parametrize("clip_value_loss", [True, False])
@pytest.mark.parametrize("optimizer", list(OPTIMIZERS))
def test_fused_update_equals_eager(optimizer, clip_value_loss):
    policy = make_policy(init_log_std=-0.2)
    hp = PPOHyperparameters(
        n_envs=8, n_steps=16, n_epochs=3, n_minibatches=4, clip_value_loss=clip_value_loss, entropy_coef=0.01
    )
    rollout = rollout_for(policy)
    eager = _updates(policy, OPTIMIZERS[optimizer], hp, rollout, fused=False)
    fused = _updates(policy, OPTIMIZERS[optimizer], hp, rollout, fused=True)
    assert_same_training(eager, fused)
    assert fused[2][-1]["epochs"] == 3


@pytest.mark.parametrize("target_kl", [1e-12, 0.02])
def test_fused_update_early_stop_and_raw_advantages_equal_eager(target_kl):
    policy = make_policy(hidden_dims=[32, 32])
    hp = PPOHyperparameters(
        n_envs=8, n_steps=16, n_epochs=6, n_minibatches=2, target_kl=target_kl, normalize_advantages=False
    )
    rollout = rollout_for(policy)
    eager = _updates(policy, OPTIMIZERS["adam_fused"], hp, rollout, fused=False, n_updates=1)
    fused = _updates(policy, OPTIMIZERS["adam_fused"], hp, rollout, fused=True, n_updates=1)
    assert_same_training(eager, fused)
    assert eager[2][0]["epochs"] == fused[2][0]["epochs"]
    if target_kl == 1e-12:
        assert fused[2][0]["epochs"] == 1


def test_optimizer_state_round_trip():
    """A fused update's optimizer state reloads into a new optimizer (and continues as the
    original does), and an eager update continues from it as it would from its own."""
    policy = make_policy()
    hp = PPOHyperparameters(n_envs=8, n_steps=16, n_epochs=2, n_minibatches=4)
    rollout = rollout_for(policy)
    make = OPTIMIZERS["adam_fused"]
    fused_policy, fused_opt, _, _ = _updates(policy, make, hp, rollout, fused=True, n_updates=1)
    eager_policy, eager_opt, _, _ = _updates(policy, make, hp, rollout, fused=False, n_updates=1)
    saved = copy.deepcopy(fused_opt.state_dict())
    assert [s["step"].item() for s in saved["state"].values()] == [8.0] * len(saved["state"])

    reloaded_policy = copy.deepcopy(fused_policy)
    reloaded_opt = make(reloaded_policy.parameters())
    reloaded_opt.load_state_dict(copy.deepcopy(saved))  # load_state_dict keeps the tensors given
    runs = []
    for p, opt, fused in (
        (fused_policy, fused_opt, True),
        (reloaded_policy, reloaded_opt, True),
        (copy.deepcopy(fused_policy), None, False),
        (eager_policy, eager_opt, False),
    ):
        if opt is None:  # the fused state, continued by the autograd step
            opt = make(p.parameters())
            opt.load_state_dict(copy.deepcopy(saved))
        torch.manual_seed(5)
        stats = ppo_update(p, opt, rollout, dataclasses.replace(hp, fused_update=fused))
        runs.append((p, opt, [stats], torch.random.get_rng_state()))
    assert_same_training(runs[0], runs[1], stat_rtol=0)  # exactly the same computation
    for p, q in zip(runs[0][0].parameters(), runs[1][0].parameters(), strict=True):
        assert torch.equal(p, q)
    assert_same_training(runs[0], runs[2])
    assert_same_training(runs[0], runs[3])


@pytest.mark.parametrize(
    ("activation", "clip_value_loss", "optimizer"),
    [("tanh", True, "adam_fused"), ("relu", False, "adamw_amsgrad")],
)
def test_compiled_fused_step_equals_fused(activation, clip_value_loss, optimizer):
    policy = make_policy(hidden_dims=[16, 16], activation=activation)
    hp = PPOHyperparameters(entropy_coef=0.01, clip_value_loss=clip_value_loss)
    batch = 64
    obs, actions, old_lp, old_v, adv, ret = minibatch(policy, batch)
    steps = []
    for compiled in (False, True):
        p = copy.deepcopy(policy)
        step = FusedPPOStep(p, OPTIMIZERS[optimizer](p.parameters()), hp)
        columns = step.columns(old_lp, adv, batch)
        for _ in range(3):
            run = step.compiled_step if compiled else step
            run(obs, actions, columns[0], old_v, columns[1], ret)
        steps.append(step)
    eager, compiled = steps
    torch.testing.assert_close(compiled.flat, eager.flat, rtol=0, atol=1e-6)
    assert_close_to_scale(eager.grad, compiled.grad, 1e-5, "grad")
    for i, (a, b) in enumerate(zip(eager.moments, compiled.moments, strict=True)):
        assert_close_to_scale(a, b, 1e-5, f"moment {i}")
    assert compiled.step_count.item() == eager.step_count.item() == 3
    for key, value in eager.stats().items():
        assert compiled.stats()[key] == pytest.approx(value, rel=1e-5, abs=1e-7)


def test_fused_step_is_used_where_supported(monkeypatch):
    made = []

    class Recording(FusedPPOStep):
        def __init__(self, *args, **kwargs):
            made.append(self)
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(ppo_module, "FusedPPOStep", Recording)
    policy = make_policy()
    rollout = rollout_for(policy)
    hp = PPOHyperparameters(n_envs=8, n_steps=16, n_epochs=1, n_minibatches=2)
    ppo_update(policy, torch.optim.Adam(policy.parameters()), rollout, hp)
    assert len(made) == 1 and made[0].n_steps == 2
    # Switched off, another optimizer, or a custom loss: autograd's step.
    ppo_update(
        policy, torch.optim.Adam(policy.parameters()), rollout, dataclasses.replace(hp, fused_update=False)
    )
    ppo_update(policy, torch.optim.SGD(policy.parameters(), lr=1e-3), rollout, hp)
    stats = ppo_update(
        policy, torch.optim.Adam(policy.parameters()), rollout, hp, loss_fn=lambda *a: ppo_loss(*a)
    )
    assert len(made) == 1 and stats["epochs"] == 1


def test_unsupported_cases_are_named():
    policy = make_policy()
    assert unsupported_reason(policy, torch.optim.Adam(policy.parameters())) is None
    assert "SGD" in unsupported_reason(policy, torch.optim.SGD(policy.parameters(), lr=1e-3))
    assert "maximize" in unsupported_reason(policy, torch.optim.Adam(policy.parameters(), maximize=True))
    assert "exactly" in unsupported_reason(policy, torch.optim.Adam(list(policy.parameters())[1:]))
    hooked = torch.optim.Adam(policy.parameters())
    hooked.register_step_post_hook(lambda *_: None)
    assert "hooks" in unsupported_reason(policy, hooked)
    image_policy = PPOPolicy(
        PPOConfig(
            input_features={"observation.image": PolicyFeature(FeatureType.VISUAL, (2, 36, 36))},
            output_features={"action": PolicyFeature(FeatureType.ACTION, (3,))},
            hidden_dims=[16],
            cnn_feature_dim=16,
        )
    )
    assert "image" in unsupported_reason(image_policy, torch.optim.Adam(image_policy.parameters()))
    with pytest.raises(ValueError, match="SGD"):
        FusedPPOStep(policy, torch.optim.SGD(policy.parameters(), lr=1e-3), PPOHyperparameters())


def test_resume_may_switch_the_fused_step(tmp_path):
    import json

    import draccus

    from lerobot_drail.runs.checkpoint import check_same_config
    from lerobot_drail.training.config import TrainConfig

    saved = json.loads(json.dumps(draccus.encode(TrainConfig())))
    path = tmp_path / "ck" / "pretrained_model" / "train_config.json"
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps(saved))
    check_same_config(tmp_path / "ck", TrainConfig(ppo=PPOHyperparameters(fused_update=False)))
    with pytest.raises(ValueError, match="ppo.clip_range"):
        check_same_config(tmp_path / "ck", TrainConfig(ppo=PPOHyperparameters(clip_range=0.1)))
