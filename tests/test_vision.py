"""Pixel-observation models: the CNN / U-Net trunks behind every policy and reward model,
uint8 handling, save/load, small learning checks, and the training loops on a pixel task."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from lerobot.configs.types import FeatureType, PolicyFeature

from lerobot_drail.blocks.nn import IdentityNormalizer
from lerobot_drail.blocks.vision import UNetDenoiser, to_unit_frames
from lerobot_drail.data.load import ExpertTransitions
from lerobot_drail.policies.bc.configuration_bc import BCConfig
from lerobot_drail.policies.bc.modeling_bc import BCPolicy
from lerobot_drail.policies.diffusion_mlp.configuration_diffusion_mlp import DiffusionMLPConfig
from lerobot_drail.policies.diffusion_mlp.modeling_diffusion_mlp import DiffusionMLPPolicy
from lerobot_drail.policies.ppo.configuration_ppo import PPOConfig
from lerobot_drail.policies.ppo.modeling_ppo import PPOPolicy
from lerobot_drail.rewards.diffail.configuration_diffail import DiffAILConfig
from lerobot_drail.rewards.diffail.modeling_diffail import DiffAILRewardModel
from lerobot_drail.rewards.drail.configuration_drail import DrailConfig
from lerobot_drail.rewards.drail.modeling_drail import DrailRewardModel
from lerobot_drail.rewards.gail.configuration_gail import GAILConfig, GAILGPConfig
from lerobot_drail.rewards.gail.modeling_gail import GAILGPRewardModel, GAILRewardModel
from lerobot_drail.rewards.wail.configuration_wail import WAILConfig
from lerobot_drail.rewards.wail.modeling_wail import WAILRewardModel
from lerobot_drail.tasks.base import TaskEnv
from lerobot_drail.tasks.registry import TaskSpec, get_task, register_task

IMG = "observation.image"
SHAPE = (2, 64, 64)  # the CarRacing observation
SMALL = (2, 36, 36)  # the smallest that the CNN (8/4/3, strides 4/2/1) accepts
TINY = (2, 16, 16)  # the U-Net needs only sides divisible by 4 (its CPU cost grows with H x W)
REWARD_MODELS = [
    (DrailRewardModel, DrailConfig),
    (DiffAILRewardModel, DiffAILConfig),
    (GAILRewardModel, GAILConfig),
    (GAILGPRewardModel, GAILGPConfig),
    (WAILRewardModel, WAILConfig),
]


def frames(n: int, shape=SHAPE, seed: int = 0) -> torch.Tensor:
    return torch.randint(
        0, 256, (n, *shape), dtype=torch.uint8, generator=torch.Generator().manual_seed(seed)
    )


def reward_model(cls, config_cls, shape=SHAPE, seed: int = 0, **kwargs):
    torch.manual_seed(seed)
    config = config_cls(hidden_dims=[32, 32], cnn_feature_dim=64, **kwargs)
    config.set_dims(shape, 3)
    return cls(config)


def policy(cls, config_cls, shape=SHAPE, seed: int = 0, **kwargs):
    torch.manual_seed(seed)
    config = config_cls(
        input_features={IMG: PolicyFeature(FeatureType.VISUAL, shape)},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (3,))},
        hidden_dims=[32, 32],
        cnn_feature_dim=64,
        **kwargs,
    )
    return cls(config)


def first_conv_grad(module: torch.nn.Module) -> torch.Tensor:
    conv = next(m for m in module.modules() if isinstance(m, torch.nn.Conv2d))
    assert conv.weight.grad is not None
    return conv.weight.grad


# --- shapes, gradients, uint8 -------------------------------------------------------------------


def test_unet_keeps_the_input_shape_and_uses_the_label():
    torch.manual_seed(0)
    net = UNetDenoiser(5, (4, 8, 16), num_classes=2)
    x = torch.randn(4, 5, 64, 64)
    t = torch.tensor([0, 10, 500, 999])
    out_pos = net(x, t, torch.ones(4, dtype=torch.long))
    out_neg = net(x, t, torch.zeros(4, dtype=torch.long))
    assert out_pos.shape == x.shape
    assert torch.isfinite(out_pos).all()
    assert (out_pos - out_neg).abs().amax(dim=(1, 2, 3)).min() > 1e-6  # every sample sees its label


def test_unet_runs_large_batches_in_chunks_with_the_same_results(monkeypatch):
    """A batch above `UNET_BATCH_CHUNK` runs in chunks: the outputs are those of each sample run
    alone batch-wise (every layer is per sample) and the gradients those of one whole pass, to
    float32 rounding; without grad the forward is what an unchunked forward gives."""
    from lerobot_drail.blocks import vision

    torch.manual_seed(0)
    net = UNetDenoiser(5, (4, 8, 16), num_classes=2)
    n = 11
    x, t, c = torch.randn(n, 5, 16, 16), torch.randint(0, 1000, (n,)), torch.randint(0, 2, (n,))
    weights = torch.linspace(-1, 1, x.numel()).view_as(x)
    sizes = []
    denoise = net._denoise
    monkeypatch.setattr(net, "_denoise", lambda x_t, emb: sizes.append(x_t.shape[0]) or denoise(x_t, emb))
    runs = {}
    for chunk in (n, 4):
        monkeypatch.setattr(vision, "UNET_BATCH_CHUNK", chunk)
        net.zero_grad()
        sizes.clear()
        out = net(x, t, c)
        assert sizes == ([n] if chunk == n else [4, 4, 3])
        (out * weights).sum().backward()
        with torch.no_grad():
            runs[chunk] = (out.detach(), [p.grad.clone() for p in net.parameters()], net(x, t, c))
    (whole, whole_grads, whole_nograd), (chunked, chunked_grads, chunked_nograd) = runs[n], runs[4]
    torch.testing.assert_close(chunked, whole, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(chunked_nograd, chunked, rtol=0, atol=0)
    torch.testing.assert_close(whole_nograd, whole, rtol=0, atol=0)
    scale = max(g.abs().max().item() for g in whole_grads)
    for g_chunked, g_whole in zip(chunked_grads, whole_grads, strict=True):
        torch.testing.assert_close(g_chunked, g_whole, rtol=1e-4, atol=1e-5 * scale)


def test_unet_channels_last_path_matches_nchw(monkeypatch):
    """The CPU fast path (channels-last + NHWC GroupNorm kernel) is the same function: equal
    outputs and gradients to float32 rounding, every GroupNorm through the kernel."""
    from lerobot_drail.blocks import group_norm

    calls = []
    apply = group_norm._GroupNormNHWC.apply
    monkeypatch.setattr(group_norm._GroupNormNHWC, "apply", lambda *a: calls.append(1) or apply(*a))
    torch.manual_seed(0)
    fast = UNetDenoiser(5, (4, 8, 16), num_classes=2)
    slow = UNetDenoiser(5, (4, 8, 16), num_classes=2, channels_last=False)
    slow.load_state_dict(fast.state_dict())
    x, t, c = torch.randn(4, 5, 32, 32), torch.tensor([0, 10, 500, 999]), torch.tensor([1, 0, 1, 0])
    outs = []
    for net in (slow, fast):
        out = net(x, t, c)
        (out * torch.linspace(-1, 1, out.numel()).view_as(out)).sum().backward()
        outs.append(out)
    n_norms = sum(isinstance(m, torch.nn.GroupNorm) for m in fast.modules())
    assert len(calls) == n_norms and outs[1].is_contiguous()
    torch.testing.assert_close(outs[1], outs[0], rtol=1e-4, atol=1e-5)
    # Biases right before a one-channel-per-group GroupNorm have a zero gradient up to rounding,
    # so the tolerance is relative to the largest gradient.
    scale = max(p.grad.abs().max().item() for p in slow.parameters())
    for (name, p_fast), p_slow in zip(fast.named_parameters(), slow.parameters(), strict=True):
        torch.testing.assert_close(p_fast.grad, p_slow.grad, rtol=1e-3, atol=1e-5 * scale, msg=name)

    from lerobot_drail.blocks.vision import UNetEncoder

    torch.manual_seed(0)
    enc_fast, enc_slow = UNetEncoder(SHAPE), UNetEncoder(SHAPE, channels_last=False)
    enc_slow.load_state_dict(enc_fast.state_dict())
    obs = frames(3)
    torch.testing.assert_close(enc_fast(obs), enc_slow(obs), rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("cls, config_cls", REWARD_MODELS, ids=lambda c: getattr(c, "name", ""))
def test_reward_model_forward_backward_on_frames(cls, config_cls):
    model = reward_model(cls, config_cls)
    expert, agent = frames(8, seed=1), frames(8, seed=2)
    actions = torch.rand(8, 3)
    loss, stats = model.discriminator_loss_normalized(expert, actions, agent, actions.flip(0))
    assert loss.dim() == 0 and math.isfinite(loss.item())
    loss.backward()
    grad = first_conv_grad(model)
    assert torch.isfinite(grad).all() and grad.abs().sum() > 0  # reaches the encoder / U-Net input
    rewards = model.predict_reward({IMG: to_unit_frames(agent), "action": actions})
    assert rewards.shape == (8,) and torch.isfinite(rewards).all()
    assert isinstance(model.obs_normalizer, IdentityNormalizer)


@pytest.mark.parametrize("cls, config_cls", REWARD_MODELS, ids=lambda c: getattr(c, "name", ""))
def test_reward_model_uint8_and_unit_float_frames_agree(cls, config_cls):
    model = reward_model(cls, config_cls)
    obs, actions = frames(6, seed=3), torch.rand(6, 3)
    torch.manual_seed(7)
    from_uint8 = model.predict_reward({IMG: obs, "action": actions})
    torch.manual_seed(7)
    from_float = model.predict_reward({IMG: obs.float() / 255.0, "action": actions})
    assert torch.equal(from_uint8, from_float)


def test_gail_reward_type_is_log_d():
    airl = reward_model(GAILRewardModel, GAILConfig)
    gail = reward_model(GAILRewardModel, GAILConfig, reward_type="gail")
    obs, actions = frames(5), torch.rand(5, 3)
    logits = airl.logits_normalized(obs, actions)
    d = torch.sigmoid(logits)
    torch.testing.assert_close(gail.reward_normalized(obs, actions), torch.log(d), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(airl.reward_normalized(obs, actions), logits)
    with pytest.raises(ValueError, match="reward_type"):
        GAILConfig(reward_type="inverse")
    with pytest.raises(ValueError, match="wail"):
        WAILConfig(reward_type="gail")


def test_policies_forward_backward_and_select_action_on_frames():
    obs, actions = frames(8), torch.rand(8, 3)
    for cls, config_cls, extra in (
        (BCPolicy, BCConfig, {}),
        (DiffusionMLPPolicy, DiffusionMLPConfig, {"sampling_steps": 5}),
    ):
        p = policy(cls, config_cls, **extra)
        loss, _ = p.forward({IMG: obs, "action": actions})
        assert math.isfinite(loss.item())
        loss.backward()
        grad = first_conv_grad(p)
        assert torch.isfinite(grad).all() and grad.abs().sum() > 0
        assert p.select_action({IMG: to_unit_frames(obs)}).shape == (8, 3)

    from lerobot_drail.training.config import PPOHyperparameters
    from lerobot_drail.training.ppo import ppo_loss

    ppo = policy(PPOPolicy, PPOConfig, stochastic_eval=False)
    action, log_prob, value = ppo.sample_normalized(obs)
    assert action.shape == (8, 3) and log_prob.shape == (8,) and value.shape == (8,)
    loss, _ = ppo_loss(
        ppo,
        obs,
        action.detach(),
        log_prob.detach(),
        value.detach(),
        torch.randn(8),
        torch.randn(8),
        PPOHyperparameters(),
    )
    loss.backward()
    assert first_conv_grad(ppo).abs().sum() > 0
    assert isinstance(ppo.obs_normalizer, IdentityNormalizer)
    torch.testing.assert_close(ppo.select_action({IMG: obs}), ppo.select_action({IMG: to_unit_frames(obs)}))


def test_policy_uint8_and_unit_float_frames_agree():
    obs = frames(4, seed=5)
    for cls, config_cls, extra in (
        (PPOPolicy, PPOConfig, {"stochastic_eval": False}),
        (BCPolicy, BCConfig, {}),
        (DiffusionMLPPolicy, DiffusionMLPConfig, {"sampling_steps": 3}),
    ):
        p = policy(cls, config_cls, **extra)
        torch.manual_seed(1)
        a = p.select_action({IMG: obs})
        torch.manual_seed(1)
        b = p.select_action({IMG: obs.float() / 255.0})
        assert torch.equal(a, b), cls.__name__


def test_vector_models_keep_their_mlp_trunks():
    config = PPOConfig(
        input_features={"observation.state": PolicyFeature(FeatureType.STATE, (6,))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (2,))},
    )
    ppo = PPOPolicy(config)
    assert ppo.encoder is None and not any(isinstance(m, torch.nn.Conv2d) for m in ppo.modules())
    drail_config = DrailConfig()
    drail_config.set_dims(6, 2)
    assert not any(isinstance(m, torch.nn.Conv2d) for m in DrailRewardModel(drail_config).modules())


# --- save / load ----------------------------------------------------------------------------------


def test_image_policy_and_reward_model_round_trip(tmp_path):
    ppo = policy(PPOPolicy, PPOConfig, stochastic_eval=False)
    ppo.save_pretrained(tmp_path / "policy")
    loaded = PPOPolicy.from_pretrained(tmp_path / "policy")
    assert loaded.config.image_shape == SHAPE
    obs = frames(3)
    assert torch.equal(ppo.select_action({IMG: obs}), loaded.select_action({IMG: obs}))

    for cls, config_cls in (REWARD_MODELS[0], REWARD_MODELS[2]):
        model = reward_model(cls, config_cls)
        model.save_pretrained(tmp_path / cls.name)
        back = cls.from_pretrained(tmp_path / cls.name)
        assert back.config.image_shape == SHAPE
        actions = torch.rand(3, 3)
        torch.manual_seed(3)
        expected = model.predict_reward({IMG: obs, "action": actions})
        torch.manual_seed(3)
        assert torch.equal(back.predict_reward({IMG: obs, "action": actions}), expected)


# --- learning -------------------------------------------------------------------------------------


def two_image_distributions(n: int, seed: int, shape=SMALL) -> tuple[torch.Tensor, torch.Tensor]:
    """ "Expert" frames are bright on the left half, "agent" frames on the right (plus noise)."""
    g = torch.Generator().manual_seed(seed)
    noise = torch.randint(0, 60, (2, n, *shape), generator=g, dtype=torch.int32)
    left = torch.zeros(shape, dtype=torch.int32)
    left[..., : shape[2] // 2] = 180
    expert = (noise[0] + left).clamp(0, 255).to(torch.uint8)
    agent = (noise[1] + left.flip(-1)).clamp(0, 255).to(torch.uint8)
    return expert, agent


@pytest.mark.parametrize(
    "cls, config_cls, lr, steps, shape",
    [(GAILRewardModel, GAILConfig, 1e-3, 40, SMALL), (DrailRewardModel, DrailConfig, 3e-3, 40, TINY)],
    ids=["gail", "drail"],
)
def test_reward_model_separates_two_image_distributions(cls, config_cls, lr, steps, shape):
    model = reward_model(cls, config_cls, shape=shape, learning_rate=lr, batch_size=16)
    optimizer = model.make_optimizer()
    actions = torch.zeros(16, 3)
    for step in range(steps):
        expert, agent = two_image_distributions(16, seed=step, shape=shape)
        loss, _ = model.discriminator_loss_normalized(expert, actions, agent, actions)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    expert, agent = two_image_distributions(64, seed=10_000, shape=shape)
    torch.manual_seed(0)
    with torch.no_grad():
        d_expert = torch.sigmoid(model.logits_normalized(expert, torch.zeros(64, 3))).mean().item()
        d_agent = torch.sigmoid(model.logits_normalized(agent, torch.zeros(64, 3))).mean().item()
    assert d_expert > 0.6 > 0.4 > d_agent, (d_expert, d_agent)


def test_bc_loss_falls_on_synthetic_frames():
    g = torch.Generator().manual_seed(0)
    obs = torch.randint(0, 256, (256, *SMALL), dtype=torch.uint8, generator=g)
    unit = to_unit_frames(obs)
    # The action is a smooth function of the frames: left/right brightness difference, mean, contrast.
    target = torch.stack(
        [
            unit[..., : SMALL[2] // 2].mean((1, 2, 3)) - unit[..., SMALL[2] // 2 :].mean((1, 2, 3)),
            unit.mean((1, 2, 3)),
            unit[:, 0].mean((1, 2)) - unit[:, 1].mean((1, 2)),
        ],
        dim=1,
    )
    target = (target - target.mean(0)) / target.std(0)
    bc = policy(BCPolicy, BCConfig, shape=SMALL)
    optimizer = torch.optim.Adam(bc.parameters(), lr=1e-3)
    first = bc.forward({IMG: obs, "action": target})[0].item()
    for _ in range(150):
        idx = torch.randint(0, 256, (64,), generator=g)
        loss, _ = bc.forward({IMG: obs[idx], "action": target[idx]})
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    last = bc.forward({IMG: obs, "action": target})[0].item()
    assert last < 0.5 * first, (first, last)


# --- training loops on a pixel task ---------------------------------------------------------------


class DotEnv(TaskEnv):
    """A dot on a 36x36 canvas; the action moves it (x, y) and the third entry is ignored.
    Observation: the previous and current frame (uint8); reward: minus the distance to the centre."""

    def __init__(self, render_mode: str | None = None):
        super().__init__(horizon=12, task_description="move the dot", render_mode=render_mode)
        self.observation_space = gym.spaces.Box(0, 255, shape=SMALL, dtype=np.uint8)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self.pos = np.zeros(2)
        self.prev = np.zeros(SMALL[1:], dtype=np.uint8)

    def _frame(self) -> np.ndarray:
        img = np.zeros(SMALL[1:], dtype=np.uint8)
        x, y = np.clip(((self.pos + 1) / 2 * (SMALL[1] - 4)).astype(int), 0, SMALL[1] - 4)
        img[y : y + 4, x : x + 4] = 255
        return img

    def _obs(self) -> np.ndarray:
        current = self._frame()
        obs, self.prev = np.stack([self.prev, current]), current
        return obs

    def _reset_sim(self, options):
        self.pos = self.np_random.uniform(-1, 1, size=2)
        self.prev = self._frame()
        return self._obs()

    def _step_sim(self, action):
        self.pos = np.clip(self.pos + 0.2 * action[:2], -1, 1)
        return self._obs(), -float(np.linalg.norm(self.pos)), False, False

    def _sim_state(self) -> dict[str, Any]:
        return {"pos": self.pos, "prev": self.prev}

    def _set_sim_state(self, state: dict[str, Any]) -> None:
        self.pos = np.asarray(state["pos"], dtype=np.float64)
        self.prev = np.asarray(state["prev"], dtype=np.uint8)


@pytest.fixture(scope="module")
def dot_task() -> TaskSpec:
    try:
        return get_task("test_dot_pixels")
    except ValueError:
        return register_task(
            TaskSpec(
                name="test_dot_pixels",
                env_type="drail_test_dot_pixels",
                gym_id="lerobot_drail/TestDotPixels-v0",
                description="move the dot",
                obs_names=("frame_prev", "frame_current"),
                action_names=("dx", "dy", "unused"),
                horizon=12,
                fps=10,
                robot_type="dot",
                make_env=DotEnv,
                success_metric=False,
                image_shape=SMALL,
            )
        )


def dot_expert(task: TaskSpec) -> ExpertTransitions:
    """Expert transitions of the dot task: move towards the centre (uint8 frames)."""
    env = task.make_env()
    obs_list, act_list, episodes = [], [], []
    for episode in range(4):
        obs, _ = env.reset(seed=episode)
        for _ in range(12):
            action = np.concatenate([np.clip(-2.0 * env.pos, -1, 1), [0.0]]).astype(np.float32)
            obs_list.append(obs)
            act_list.append(action)
            episodes.append(episode)
            obs, *_ = env.step(action)
    return ExpertTransitions(
        obs=torch.from_numpy(np.stack(obs_list)),
        actions=torch.from_numpy(np.stack(act_list)),
        episode_index=torch.tensor(episodes),
        n_episodes=4,
    )


def test_adversarial_training_loop_on_pixels(dot_task, tmp_path, monkeypatch):
    from lerobot_drail.training import online as adversarial
    from lerobot_drail.training.config import PPOHyperparameters, TrainConfig

    expert = dot_expert(dot_task)
    assert expert.obs.dtype == torch.uint8
    monkeypatch.setattr(adversarial, "load_expert", lambda cfg, task, **kw: expert)
    captured = {}
    collect = adversarial.RolloutCollector.collect

    def spy(self):
        rollout = collect(self)
        captured["obs"] = rollout.obs
        return rollout

    monkeypatch.setattr(adversarial.RolloutCollector, "collect", spy)
    cfg = TrainConfig(
        task=dot_task.name,
        policy=PPOConfig(hidden_dims=[32], cnn_feature_dim=32),
        reward_model=DrailConfig(batch_size=16, reward_type="gail"),
        ppo=PPOHyperparameters(n_envs=2, n_steps=16, n_epochs=1, n_minibatches=2),
        total_env_steps=64,
        output_dir=str(tmp_path / "run"),
        progress=False,
    )
    cfg.eval.n_episodes, cfg.eval.n_envs, cfg.eval.every_env_steps = 2, 2, 0
    result = adversarial.train(cfg)
    assert captured["obs"].dtype == torch.uint8 and captured["obs"].shape == (16, 2, *SMALL)
    assert result.final_eval["overall"]["n_episodes"] == 2
    loaded = PPOPolicy.from_pretrained(result.checkpoint / "pretrained_model")
    assert loaded.config.image_shape == SMALL
    reward = DrailRewardModel.from_pretrained(result.checkpoint / "reward_model")
    assert reward.config.reward_type == "gail" and reward.config.image_shape == SMALL


def test_offline_bc_on_pixels(dot_task, tmp_path, monkeypatch):
    from lerobot_drail.runs.checkpoint import load_policy
    from lerobot_drail.runs.evaluation import evaluate_policy
    from lerobot_drail.training import offline
    from lerobot_drail.training.config import TrainConfig

    expert = dot_expert(dot_task)
    monkeypatch.setattr(offline, "load_expert", lambda *a, **k: expert)
    cfg = TrainConfig(
        task=dot_task.name,
        policy=BCConfig(hidden_dims=[32], cnn_feature_dim=32, optimizer_lr=1e-3),
        reward_model=None,
        epochs=3,
        batch_size=16,
        output_dir=str(tmp_path / "bc"),
        progress=False,
    )
    cfg.eval.n_episodes, cfg.eval.n_envs = 2, 2
    result = offline.train_offline(cfg)
    policy_, pre, post, _ = load_policy(result.checkpoint)
    assert policy_.config.image_shape == SMALL
    info = evaluate_policy(policy_, dot_task, n_episodes=2, n_envs=2, preprocessor=pre, postprocessor=post)
    assert info["overall"]["n_episodes"] == 2
