"""The fused discriminator step of DRAIL and DiffAIL (hand-written backward of the MLP denoiser)
and the fused Adam step against the autograd path they replace."""

import copy
import logging

import pytest
import torch
from lerobot.rewards.factory import make_reward_model

from lerobot_drail.blocks.optim import fused_adam_step
from lerobot_drail.rewards.diffail.configuration_diffail import DiffAILConfig
from lerobot_drail.rewards.diffusion_discriminator import FusedDiscriminatorStep, fused_discriminator_grads
from lerobot_drail.rewards.drail.configuration_drail import DrailConfig
from lerobot_drail.training.config import TrainConfig
from lerobot_drail.training.online import (
    discriminator_step,
    relabel_rewards,
    resolve_discriminator_step,
    update_discriminator,
)

CONFIGS = {"drail": DrailConfig, "diffail": DiffAILConfig}


def make_model(kind: str, seed: int = 0, **kwargs):
    torch.manual_seed(seed)
    config = CONFIGS[kind](hidden_dims=[32, 32, 32], num_diffusion_steps=50, batch_size=16, **kwargs)
    config.set_dims(6, 2)
    return make_reward_model(config)


class _Rollout:
    """The part of `training.rollout.Rollout` the discriminator update and relabelling read."""

    def __init__(self, n_steps: int = 16, n_envs: int = 8, seed: int = 7):
        generator = torch.Generator().manual_seed(seed)
        self.n_steps, self.n_envs = n_steps, n_envs
        self.obs = torch.randn(n_steps * n_envs, 6, generator=generator)
        self.actions = torch.randn(n_steps * n_envs, 2, generator=generator)
        self.rewards = torch.zeros(n_steps, n_envs)
        self.done = torch.zeros(n_steps, n_envs)

    def flat(self, name: str) -> torch.Tensor:
        return self.obs if name == "obs" else self.actions


def _expert(n: int = 200, seed: int = 8) -> tuple[torch.Tensor, torch.Tensor]:
    generator = torch.Generator().manual_seed(seed)
    return torch.randn(n, 6, generator=generator) + 1.0, torch.randn(n, 2, generator=generator)


@pytest.mark.parametrize(("n", "n_blocks"), [(512, 4), (256, 2), (8, 1), (12, 2)])
def test_block_timesteps_are_the_per_block_draws(n, n_blocks):
    model = make_model("drail")
    torch.manual_seed(0)
    ours = model.block_timesteps(n, n_blocks, torch.device("cpu"))
    rng = torch.get_rng_state()
    torch.manual_seed(0)
    blocks = [model.schedule.antithetic_timesteps(n // n_blocks) for _ in range(n_blocks)]
    assert torch.equal(ours, torch.cat(blocks))
    assert torch.equal(torch.get_rng_state(), rng)


@pytest.mark.parametrize("kind", sorted(CONFIGS))
def test_fused_grads_equal_autograd(kind):
    model = make_model(kind)
    expert_obs, expert_act = torch.randn(16, 6), torch.randn(16, 2)
    agent_obs, agent_act = torch.randn(16, 6), torch.randn(16, 2)
    torch.manual_seed(3)
    loss, stats = model.discriminator_loss_normalized(expert_obs, expert_act, agent_obs, agent_act)
    reference = torch.autograd.grad(loss, list(model.denoiser.parameters()))
    torch.manual_seed(3)  # the same draws, in the same order
    with torch.no_grad():
        x0, cond, t = model.diffusion_inputs(
            torch.cat([expert_obs, agent_obs]), torch.cat([expert_act, agent_act]), 2
        )
        fused_stats, grads = fused_discriminator_grads(model, x0, cond, t, torch.randn_like(x0), 16)
    assert {k: v.item() for k, v in fused_stats.items()} == pytest.approx(stats, rel=1e-6, abs=1e-7)
    for (name, _), ours, theirs in zip(model.denoiser.named_parameters(), grads, reference, strict=True):
        assert ours.shape == theirs.shape, name
        torch.testing.assert_close(ours, theirs, rtol=1e-5, atol=1e-8, msg=name)


@pytest.mark.parametrize("kind", sorted(CONFIGS))
def test_fused_updates_follow_autograd(kind):
    # Two iterations of 8 minibatch steps each: the same statistics, parameters and Adam state to
    # float rounding, and the same random stream afterwards.
    models = {step_kind: make_model(kind) for step_kind in ("autograd", "fused")}
    expert_obs, expert_act = _expert()
    rollout = _Rollout()
    results, rng, optimizers = {}, {}, {}
    for step_kind, model in models.items():
        optimizer = optimizers[step_kind] = model.make_optimizer()
        step = discriminator_step(model, optimizer, step_kind)
        assert isinstance(step, FusedDiscriminatorStep) == (step_kind == "fused")
        torch.manual_seed(11)
        results[step_kind] = [
            update_discriminator(model, optimizer, expert_obs, expert_act, rollout, step) for _ in range(2)
        ]
        rng[step_kind] = torch.get_rng_state()
    assert torch.equal(rng["autograd"], rng["fused"])
    for ours, theirs in zip(results["fused"], results["autograd"], strict=True):
        assert ours == pytest.approx(theirs, rel=1e-5, abs=1e-6)
    ref, fused = models["autograd"], models["fused"]
    for (name, theirs), ours in zip(ref.named_parameters(), fused.parameters(), strict=True):
        torch.testing.assert_close(ours, theirs, rtol=1e-4, atol=2e-6, msg=name)
    for p_ref, p_fused in zip(ref.parameters(), fused.parameters(), strict=True):
        ref_state, fused_state = optimizers["autograd"].state[p_ref], optimizers["fused"].state[p_fused]
        assert ref_state["step"].item() == fused_state["step"].item() == 16
        torch.testing.assert_close(fused_state["exp_avg"], ref_state["exp_avg"], rtol=1e-4, atol=1e-8)
        torch.testing.assert_close(fused_state["exp_avg_sq"], ref_state["exp_avg_sq"], rtol=1e-4, atol=1e-12)


@pytest.mark.parametrize("kind", sorted(CONFIGS))
@pytest.mark.parametrize("n", [1100, 37])  # several chunks of the chunked forward; an odd batch
def test_fused_relabel_equals_autograd(kind, n):
    model = make_model(kind, reward_type="gail", reward_offset=0.5)
    obs, actions = torch.randn(n, 6), torch.randn(n, 2)
    torch.manual_seed(5)
    reference = model.reward_normalized(obs, actions)
    rng = torch.get_rng_state()
    torch.manual_seed(5)
    ours = model.fused_reward_normalized(obs, actions)
    torch.testing.assert_close(ours, reference, rtol=1e-5, atol=1e-6)
    assert torch.equal(torch.get_rng_state(), rng)


def test_relabel_rewards_fused_equals_autograd():
    model = make_model("drail", normalize_reward=True)
    out = {}
    for fused in (False, True):
        rollout, running_return = _Rollout(), torch.zeros(8)
        torch.manual_seed(2)
        relabel_rewards(copy.deepcopy(model), rollout, running_return, fused=fused)
        out[fused] = rollout.rewards.clone(), running_return.clone()
    torch.testing.assert_close(out[True][0], out[False][0], rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(out[True][1], out[False][1], rtol=1e-5, atol=1e-6)


def test_optimizer_state_round_trips():
    # Stopping after 8 fused steps, saving the model and the optimizer and loading them into a new
    # pair continues exactly as without the stop.
    expert_obs, expert_act = _expert()
    rollout = _Rollout()
    model = make_model("drail")
    optimizer = model.make_optimizer()
    torch.manual_seed(4)
    update_discriminator(
        model, optimizer, expert_obs, expert_act, rollout, discriminator_step(model, optimizer)
    )
    saved_model, saved_optimizer = copy.deepcopy(model.state_dict()), copy.deepcopy(optimizer.state_dict())
    rng = torch.get_rng_state()
    update_discriminator(
        model, optimizer, expert_obs, expert_act, rollout, discriminator_step(model, optimizer)
    )

    resumed = make_model("drail", seed=99)
    resumed.load_state_dict(saved_model)
    resumed_optimizer = resumed.make_optimizer()
    resumed_optimizer.load_state_dict(saved_optimizer)
    torch.set_rng_state(rng)
    step = discriminator_step(resumed, resumed_optimizer)
    update_discriminator(resumed, resumed_optimizer, expert_obs, expert_act, rollout, step)
    for (name, ours), theirs in zip(resumed.named_parameters(), model.parameters(), strict=True):
        assert torch.equal(ours, theirs), name
    for key, value in optimizer.state_dict()["state"].items():
        for field, tensor in value.items():
            assert torch.equal(resumed_optimizer.state_dict()["state"][key][field], tensor), (key, field)


def test_fused_adam_step_is_optimizer_step():
    # The same kernel on the same tensors: bit for bit, hooks included; before any state exists
    # (the first step) it is optimizer.step() itself.
    torch.manual_seed(0)
    models = [make_model("drail"), make_model("drail")]
    optimizers = [m.make_optimizer() for m in models]
    calls = []
    optimizers[1].register_step_pre_hook(lambda *_: calls.append("pre"))
    optimizers[1].register_step_post_hook(lambda *_: calls.append("post"))
    for step in range(5):
        grads = [torch.randn_like(p) * 10.0**-step for p in models[0].parameters()]
        for model in models:
            for param, grad in zip(model.parameters(), grads, strict=True):
                param.grad = grad.clone()
        optimizers[0].step()
        fused_adam_step(optimizers[1])
    assert calls == ["pre", "post"] * 5
    for ours, theirs in zip(models[1].parameters(), models[0].parameters(), strict=True):
        assert torch.equal(ours, theirs)
    for ours, theirs in zip(optimizers[1].state.values(), optimizers[0].state.values(), strict=True):
        assert all(torch.equal(ours[k], theirs[k]) for k in ("step", "exp_avg", "exp_avg_sq"))


def test_fused_adam_step_falls_back_to_step_for_other_optimizers():
    param = torch.nn.Parameter(torch.ones(3))
    param.grad = torch.ones(3)
    optimizer = torch.optim.SGD([param], lr=0.5)
    fused_adam_step(optimizer)
    assert torch.equal(param.detach(), torch.full((3,), 0.5))


def test_kinds_and_selection():
    drail = make_model("drail")
    optimizer = drail.make_optimizer()
    assert isinstance(discriminator_step(drail, optimizer, "fused"), FusedDiscriminatorStep)
    assert not isinstance(discriminator_step(drail, optimizer, "autograd"), FusedDiscriminatorStep)
    with pytest.raises(ValueError, match="discriminator_step"):
        discriminator_step(drail, optimizer, "auto")
    # Image models keep autograd.
    config = DrailConfig(unet_channels=[4, 8], batch_size=4)
    config.set_dims((3, 16, 16), 2)
    image = make_reward_model(config)
    assert not image.supports_fused_step
    assert not isinstance(discriminator_step(image, image.make_optimizer(), "fused"), FusedDiscriminatorStep)
    with pytest.raises(ValueError, match="image"):
        FusedDiscriminatorStep(image, image.make_optimizer())
    # So do models whose parameters are not float32 CPU tensors (a GPU run).
    double = make_model("drail").double()
    assert not double.supports_fused_step
    assert not isinstance(
        discriminator_step(double, double.make_optimizer(), "fused"), FusedDiscriminatorStep
    )
    # "auto" follows `compile`; other values are refused.
    assert resolve_discriminator_step(TrainConfig()) == "fused"
    assert resolve_discriminator_step(TrainConfig(compile=True)) == "compiled"
    assert resolve_discriminator_step(TrainConfig(compile=True, discriminator_step="fused")) == "fused"
    with pytest.raises(ValueError, match="discriminator_step"):
        TrainConfig(discriminator_step="sparse")


def test_compile_failure_falls_back_to_the_uncompiled_step(caplog):
    models = [make_model("diffail"), make_model("diffail")]
    steps = [FusedDiscriminatorStep(m, m.make_optimizer()) for m in models]

    def broken(*_args, **_kwargs):
        raise RuntimeError("no C++ compiler")

    steps[1].grads_fn, steps[1].compiled = broken, True
    batch = [torch.randn(16, 6), torch.randn(16, 2), torch.randn(16, 6), torch.randn(16, 2)]
    with caplog.at_level(logging.WARNING):
        for step in steps:
            torch.manual_seed(1)
            step(*batch)
    assert "uncompiled" in caplog.text and not steps[1].compiled
    for ours, theirs in zip(models[1].parameters(), models[0].parameters(), strict=True):
        assert torch.equal(ours, theirs)


def test_compiled_step_follows_fused():
    models = {kind: make_model("drail") for kind in ("fused", "compiled")}
    expert_obs, expert_act = _expert()
    rollout = _Rollout(n_steps=8)
    stats = {}
    for kind, model in models.items():
        optimizer = model.make_optimizer()
        torch.manual_seed(6)
        stats[kind] = update_discriminator(
            model, optimizer, expert_obs, expert_act, rollout, discriminator_step(model, optimizer, kind)
        )
    assert stats["compiled"] == pytest.approx(stats["fused"], rel=1e-5, abs=1e-6)
    for (name, theirs), ours in zip(
        models["fused"].named_parameters(), models["compiled"].parameters(), strict=True
    ):
        torch.testing.assert_close(ours, theirs, rtol=1e-4, atol=2e-6, msg=name)
