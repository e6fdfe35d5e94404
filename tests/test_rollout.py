"""The rollout collector: bit for bit the per-step torch algorithm it replaced, and exact resume."""

from __future__ import annotations

import importlib.util
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.utils.constants import ACTION

from lerobot_drail.blocks.features import observation_features
from lerobot_drail.blocks.nn import HostMeanStd, RunningMeanStd
from lerobot_drail.policies.ppo.configuration_ppo import PPOConfig
from lerobot_drail.policies.ppo.modeling_ppo import PPOPolicy
from lerobot_drail.tasks.base import BatchedEnv, TaskEnv
from lerobot_drail.tasks.maze import MAZE
from lerobot_drail.training.rollout import Rollout, RolloutCollector

ROOT = Path(__file__).resolve().parents[1]

ROLLOUT_FIELDS = (
    "obs",
    "actions",
    "env_actions",
    "log_probs",
    "values",
    "rewards",
    "env_rewards",
    "done",
    "bootstrap",
    "last_value",
)


def _load_benchmark():
    """scripts/bench/rollout.py, whose `ReferenceCollector` is the reference collector."""
    spec = importlib.util.spec_from_file_location("bench_rollout", ROOT / "scripts" / "bench" / "rollout.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


ReferenceCollector = _load_benchmark().ReferenceCollector


class ScaleEnv(TaskEnv):
    """Observations whose columns mix magnitudes from 1e-7 to 1e4 (so float64 sums round),
    random terminations and a 9-step horizon (episode ends at many different steps), actions
    wider than the action box (clipping)."""

    def __init__(self) -> None:
        super().__init__(horizon=9, task_description="scales")
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(5,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-0.5, 0.5, shape=(3,), dtype=np.float32)
        self.x = np.zeros(5)

    def _obs(self) -> np.ndarray:
        scales = 10.0 ** self.np_random.uniform(-7, 4, size=5)
        return self.x * scales + np.array([0.0, 3e3, -1e-5, 1.0, 0.0])

    def _reset_sim(self, options):
        self.x = self.np_random.standard_normal(5)
        return self._obs()

    def _step_sim(self, action):
        self.x = self.x + np.resize(action, 5)
        terminated = bool(self.np_random.uniform() < 0.08)
        return self._obs(), float(self.x[0]), bool(self.x[1] > 0.5), terminated

    def _sim_state(self) -> dict[str, Any]:
        return {"x": self.x}

    def _set_sim_state(self, state: dict[str, Any]) -> None:
        self.x = np.asarray(state["x"], dtype=np.float64)


class NoiseFrameEnv(TaskEnv):
    """Random uint8 frames (2, 36, 36) with a 5-step horizon: the pixel path."""

    def __init__(self) -> None:
        super().__init__(horizon=5, task_description="frames")
        self.observation_space = gym.spaces.Box(0, 255, shape=(2, 36, 36), dtype=np.uint8)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

    def _frame(self) -> np.ndarray:
        return self.np_random.integers(0, 256, size=(2, 36, 36)).astype(np.uint8)

    def _reset_sim(self, options):
        return self._frame()

    def _step_sim(self, action):
        return self._frame(), float(action[0]), False, False

    def _sim_state(self) -> dict[str, Any]:
        return {}

    def _set_sim_state(self, state: dict[str, Any]) -> None:
        pass


class StagingCollector(RolloutCollector):
    """`RolloutCollector` on the path it takes for a policy on another device (host arrays copied
    into the buffer once per rollout, observations and actions through explicit copies), run on
    the CPU."""

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self._on_cpu = False
        self._host = self._host_arrays()
        assert not np.shares_memory(self._host["done"], self.rollout.done.numpy())


def make_policy(obs_shape: tuple[int, ...], action_dim: int, seed: int, **options: Any) -> PPOPolicy:
    torch.manual_seed(seed)
    config = PPOConfig(device="cpu", **options)
    config.input_features = observation_features(obs_shape)
    config.output_features = {ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(action_dim,))}
    return PPOPolicy(config)


def perturb_(policies: list[PPOPolicy], seed: int) -> None:
    """The same random weight change on each policy (what a PPO update would do)."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for params in zip(*(p.parameters() for p in policies), strict=True):
            delta = 0.1 * torch.randn(params[0].shape, generator=gen)
            for p in params:
                p.add_(delta)


def assert_same_rollout(a: Rollout, b: Rollout) -> None:
    for name in ROLLOUT_FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert torch.equal(x, y), name


def assert_same_normalizer(a: PPOPolicy, b: PPOPolicy) -> None:
    sa, sb = a.obs_normalizer.state_dict(), b.obs_normalizer.state_dict()
    assert sa.keys() == sb.keys()
    for key in sa:
        assert sa[key].dtype == sb[key].dtype and torch.equal(sa[key], sb[key]), key


def compare_collectors(
    make_envs: Callable[[], BatchedEnv],
    obs_shape: tuple[int, ...],
    action_dim: int,
    n_steps: int,
    iterations: int,
    collector: type[RolloutCollector] = RolloutCollector,
    **policy_options: Any,
) -> int:
    """Run the reference and the new collector side by side (same weights, same torch RNG
    state), with a weight change between iterations; returns the number of episode ends."""
    ref_policy = make_policy(obs_shape, action_dim, seed=3, **policy_options)
    new_policy = make_policy(obs_shape, action_dim, seed=3, **policy_options)
    ref = ReferenceCollector(make_envs(), ref_policy, n_steps, seed=11)
    new = collector(make_envs(), new_policy, n_steps, seed=11)
    torch.manual_seed(0)
    ends = 0
    for iteration in range(iterations):
        rng = torch.get_rng_state()
        expected = ref.collect()
        rng_after = torch.get_rng_state()
        torch.set_rng_state(rng)
        got = new.collect()
        assert torch.equal(torch.get_rng_state(), rng_after)  # the same draws
        assert_same_rollout(expected, got)
        assert_same_normalizer(ref_policy, new_policy)
        episodes = ref.episodes.pop()
        assert new.episodes.pop() == episodes
        assert new.episodes.state_dict() == ref.episodes.state_dict()
        assert np.array_equal(new.obs, ref.obs.numpy())
        ends += len(episodes)
        perturb_([ref_policy, new_policy], seed=iteration)
    return ends


@pytest.mark.parametrize("collector", [RolloutCollector, StagingCollector])
def test_collector_matches_the_reference_with_truncations_and_terminations(collector):
    def make_envs() -> BatchedEnv:
        return BatchedEnv([ScaleEnv() for _ in range(7)])

    assert compare_collectors(make_envs, (5,), 3, n_steps=13, iterations=4, collector=collector) > 20


def test_collector_matches_the_reference_on_maze():
    def make_envs() -> BatchedEnv:
        return MAZE.make_batched_env(6, horizon=25)

    assert compare_collectors(make_envs, (6,), 2, n_steps=40, iterations=3) >= 24


def test_collector_matches_the_reference_with_relu_and_a_frozen_normaliser():
    def make_envs() -> BatchedEnv:
        return BatchedEnv([ScaleEnv() for _ in range(4)])

    original = RunningMeanStd.__init__

    def frozen_init(self, *args, **kwargs):
        original(self, *args, **kwargs)
        self.frozen = True

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(RunningMeanStd, "__init__", frozen_init)
        compare_collectors(make_envs, (5,), 3, n_steps=6, iterations=2, activation="relu", hidden_dims=[16])


@pytest.mark.parametrize("collector", [RolloutCollector, StagingCollector])
def test_collector_matches_the_reference_on_pixels(collector):
    def make_envs() -> BatchedEnv:
        return BatchedEnv([NoiseFrameEnv() for _ in range(3)])

    compare_collectors(
        make_envs,
        (2, 36, 36),
        2,
        n_steps=7,
        iterations=2,
        collector=collector,
        hidden_dims=[16],
        cnn_feature_dim=16,
    )


def test_host_mean_std_is_the_module_bit_for_bit():
    rng = np.random.default_rng(0)
    rms = RunningMeanStd(4)
    host = HostMeanStd(rms)
    for i in range(300):
        n = int(rng.choice([1, 2, 3, 7, 10, 32]))
        scales = 10.0 ** rng.uniform(-8, 5, size=(n, 4))
        batch = (rng.standard_normal((n, 4)) * scales + 10.0 ** rng.uniform(-3, 3, size=4)).astype(np.float32)
        if i % 5 == 0:
            batch[:, 1] = 0.0
        rms.update(torch.from_numpy(batch))
        host.update(batch)
        assert np.array_equal(host.mean, rms.mean.numpy()) and np.array_equal(host.var, rms.var.numpy())
        assert host.count == float(rms.count)
        assert np.array_equal(host.normalize(batch), rms.normalize(torch.from_numpy(batch)).numpy())
    fresh = RunningMeanStd(4)
    host.normalizer = fresh
    host.write_back()
    for key, value in rms.state_dict().items():
        assert torch.equal(fresh.state_dict()[key], value), key


def test_collector_resumes_exactly_from_its_state_dict():
    """Collector A runs two iterations, its state goes through JSON into collector B (fresh envs,
    A's weights and statistics); both then collect the same rollouts."""

    def make_envs() -> BatchedEnv:
        return MAZE.make_batched_env(4, horizon=30)

    policy_a = make_policy((6,), 2, seed=1)
    a = RolloutCollector(make_envs(), policy_a, n_steps=20, seed=5)
    torch.manual_seed(0)
    a.collect()
    a.collect()
    a.episodes.pop()
    policy_b = make_policy((6,), 2, seed=2)
    policy_b.load_state_dict(policy_a.state_dict())
    b = RolloutCollector(make_envs(), policy_b, n_steps=20, seed=99)
    b.load_state_dict(json.loads(json.dumps(a.state_dict())))
    for _ in range(2):
        rng = torch.get_rng_state()
        expected = a.collect()
        expected = Rollout(**{name: getattr(expected, name).clone() for name in ROLLOUT_FIELDS})
        torch.set_rng_state(rng)
        assert_same_rollout(expected, b.collect())
        assert_same_normalizer(policy_a, policy_b)
        assert a.episodes.pop() == b.episodes.pop()


def test_collector_steps_with_one_torch_thread_and_restores_the_count():
    """The rollout runs its torch ops on one intra-op thread (the env's threads keep the other
    cores) and leaves the trainer's thread count as it found it, also when the env raises."""
    envs = MAZE.make_batched_env(2, horizon=10)
    collector = RolloutCollector(envs, make_policy((6,), 2, seed=1), n_steps=3, seed=0)
    seen: list[int] = []
    step = envs.step

    def recording_step(actions: np.ndarray):
        seen.append(torch.get_num_threads())
        return step(actions)

    envs.step = recording_step
    previous = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        collector.collect()
        assert seen == [1, 1, 1]
        assert torch.get_num_threads() == 2

        def failing_step(actions: np.ndarray):
            raise RuntimeError("simulator failed")

        envs.step = failing_step
        with pytest.raises(RuntimeError, match="simulator failed"):
            collector.collect()
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(previous)


@pytest.mark.parametrize("clip_actions", [False, True])
def test_the_stored_action_is_the_sample_or_its_clip(clip_actions):
    """Without clip_actions the rollout stores the raw Gaussian sample (the env executes it
    clipped); with it the clipped action is stored and executed. Either way the log-probabilities
    are those of the raw samples (the original takes them before clipping) and the envs see the
    same actions."""

    def collect(clip: bool) -> Rollout:
        policy = make_policy((6,), 2, seed=3, init_log_std=1.0)
        collector = RolloutCollector(
            MAZE.make_batched_env(4, horizon=30), policy, 20, seed=0, clip_actions=clip
        )
        torch.manual_seed(7)
        return collector.collect()

    raw, ro = collect(False), collect(clip_actions)
    assert (raw.actions.abs() > 1).any(), "the test needs samples outside the action space"
    assert torch.equal(ro.env_actions, raw.actions.clamp(-1, 1))
    assert torch.equal(ro.log_probs, raw.log_probs)
    assert torch.equal(ro.obs, raw.obs)
    assert torch.equal(ro.actions, raw.env_actions if clip_actions else raw.actions)


@pytest.mark.parametrize("bootstrap", [True, False])
def test_truncated_steps_bootstrap_only_when_asked(bootstrap):
    """A step cut by the time limit gets V(final observation) as its bootstrap, or 0 (an episode
    end, the original without --use-proper-time-limits); the rest of the rollout is the same."""

    def collect(flag: bool) -> Rollout:
        collector = RolloutCollector(
            MAZE.make_batched_env(3, horizon=7),
            make_policy((6,), 2, seed=3),
            20,
            seed=0,
            bootstrap_truncations=flag,
        )
        torch.manual_seed(7)
        return collector.collect()

    with_values, ro = collect(True), collect(bootstrap)
    truncated = with_values.bootstrap != 0
    assert truncated.sum() >= 3 * 2, "every env hits its 7-step horizon twice in 20 steps"
    assert torch.equal(ro.done, with_values.done) and torch.equal(ro.actions, with_values.actions)
    assert torch.equal(ro.bootstrap, with_values.bootstrap if bootstrap else torch.zeros_like(ro.bootstrap))
