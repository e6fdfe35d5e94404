"""CarRacing: observation, fast renderer, expert, exact resume, image datasets, LeRobot glue."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lerobot_drail.tasks import get_task
from lerobot_drail.tasks.base import BatchedEnv
from lerobot_drail.tasks.car_racing import CarRacingEnv, CarRacingExpert

TASK = get_task("car_racing")


def _drive(env: CarRacingEnv, n: int, seed: int = 0) -> tuple[list[np.ndarray], list[np.ndarray], float]:
    """n expert steps after a seeded reset: (observations incl. the reset one, actions, return)."""
    obs, _ = env.reset(seed=seed)
    expert = CarRacingExpert()
    expert.reset(env, obs)
    observations, actions, ret = [obs], [], 0.0
    for _ in range(n):
        action = expert.act(obs)
        obs, reward, terminated, truncated, _ = env.step(action)
        observations.append(obs)
        actions.append(action)
        ret += reward
        assert not (terminated or truncated)
    return observations, actions, ret


def test_spec_and_spaces():
    assert TASK.image_shape == (2, 64, 64) and TASK.is_image and not TASK.success_metric
    assert TASK.obs_names == ("frame_prev", "frame_current") and TASK.horizon == 1000
    assert TASK.default_transitions == 671
    env = TASK.make_env()
    assert env.observation_space.shape == (2, 64, 64) and env.observation_space.dtype == np.uint8
    np.testing.assert_array_equal(env.action_space.low, [-1, 0, 0])
    with pytest.raises(ValueError, match="renderer"):
        CarRacingEnv(renderer="opengl")


def test_frame_stacking():
    env = TASK.make_env()
    observations, _, _ = _drive(env, 5)
    first = observations[0]
    assert first.shape == (2, 64, 64) and first.dtype == np.uint8
    np.testing.assert_array_equal(first[0], first[1])  # reset: both slots hold the first frame
    for prev, nxt in zip(observations, observations[1:], strict=False):
        np.testing.assert_array_equal(nxt[0], prev[1])  # step: the current frame moves back
    assert not np.array_equal(observations[-1][1], observations[-1][0])
    # The same seed gives the same track and frames.
    again, _ = TASK.make_env().reset(seed=0)
    np.testing.assert_array_equal(again, first)
    other, _ = TASK.make_env().reset(seed=1)
    assert not np.array_equal(other, first)


def test_fast_renderer_matches_reference():
    fast, ref = CarRacingEnv(renderer="fast"), CarRacingEnv(renderer="reference")
    fast_obs, actions, _ = _drive(fast, 60, seed=3)
    ref.reset(seed=3)
    mad = []
    for t, action in enumerate(actions):
        ref_obs, *_ = ref.step(action)
        diff = np.abs(ref_obs[1].astype(int) - fast_obs[t + 1][1].astype(int))
        mad.append(diff.mean())
    # Measured about 0.3-0.7 gray levels; a wrong camera, colour or zoom gives tens.
    assert max(mad) < 1.5, max(mad)
    assert np.mean(mad) < 1.0


def test_expert_drives_forward_and_collects_reward():
    env = TASK.make_env()
    _, actions, ret = _drive(env, 200, seed=7)
    inner = env.unwrapped.car_env
    assert inner.tile_visited_count > 40, inner.tile_visited_count
    assert ret > 100, ret
    assert np.mean([a[1] for a in actions]) > 0.2  # it accelerates


def test_batched_env_images_and_exact_resume():
    envs = TASK.make_batched_env(2)
    obs = envs.reset(seed=10)
    assert obs.shape == (2, 2, 64, 64) and obs.dtype == np.uint8
    rng = np.random.default_rng(0)
    actions = np.stack([rng.uniform([-1, 0.3, 0], [1, 1, 0.1], size=(2, 3)) for _ in range(40)])
    for a in actions[:25]:
        step = envs.step(a.astype(np.float32))
    assert step.obs.dtype == np.uint8 and step.final_obs.shape == (2, 2, 64, 64)
    state = envs.get_state()
    expected = [envs.step(a.astype(np.float32)) for a in actions[25:]]

    resumed = TASK.make_batched_env(2)
    resumed.reset(seed=99)
    np.testing.assert_array_equal(resumed.set_state(state), step.obs)
    # The replayed envs reproduce the saved observations themselves, not only the runner's copy.
    np.testing.assert_array_equal(np.stack([env._frames for env in resumed.envs]), step.obs)
    for a, want in zip(actions[25:], expected, strict=True):
        got = resumed.step(a.astype(np.float32))
        np.testing.assert_array_equal(got.obs, want.obs)
        np.testing.assert_array_equal(got.reward, want.reward)
    envs.close()
    resumed.close()


def test_resume_replays_the_saved_frames():
    env = TASK.make_env()
    observations, _, _ = _drive(env, 12, seed=5)
    state = env.get_state()
    other = TASK.make_env()
    other.reset(seed=0)
    other.set_state(state)
    np.testing.assert_array_equal(other._frames, observations[-1])
    assert other.elapsed_steps == 12


def test_image_dataset_round_trip(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_drail.data.load import DatasetError, load_expert_transitions
    from lerobot_drail.data.record import record_expert_dataset
    from lerobot_drail.data.writer import dataset_features

    features = dataset_features(TASK)
    assert features["observation.image"]["shape"] == (64, 64, 2) and "observation.state" not in features
    root = tmp_path / "car_racing"
    summary = record_expert_dataset(TASK, root, "test/car_racing", n_transitions=25, seed=4)
    assert summary.n_frames == 25 and summary.n_episodes == 1
    data = load_expert_transitions(root, task=TASK, trim_at_success=False)
    assert data.obs.shape == (25, 2, 64, 64) and data.obs.dtype == torch.uint8
    assert data.actions.shape == (25, 3)
    reset_obs, _ = TASK.make_env().reset(seed=4)
    np.testing.assert_array_equal(data.obs[0].numpy(), reset_obs)
    torch.testing.assert_close(data.obs[1, 0], data.obs[0, 1])  # stacked frames shift

    ds = LeRobotDataset("test/car_racing", root=root)
    assert len(ds) == 25
    for i in (0, 13, 24):
        item = ds[i]["observation.image"]
        assert item.shape == (2, 64, 64) and item.dtype == torch.float32
        torch.testing.assert_close((item * 255).round().to(torch.uint8), data.obs[i], rtol=0, atol=0)
    assert bool(ds[24]["next.done"]) and not bool(ds[0]["next.done"])
    assert not (root / "images").exists()  # the PNGs live in the parquet files
    with pytest.raises(DatasetError, match="lacks the required feature.*observation.state"):
        load_expert_transitions(root, task=get_task("maze"), trim_at_success=False)


def test_lerobot_env_exposes_pixels():
    from lerobot.envs.configs import EnvConfig
    from lerobot.envs.utils import preprocess_observation

    from lerobot_drail.tasks import lerobot_envs

    cfg = EnvConfig.get_choice_class(TASK.env_type)()
    assert cfg.features["pixels"].type.name == "VISUAL" and cfg.features["pixels"].shape == (64, 64, 2)
    assert cfg.features_map["pixels"] == "observation.image"
    env = lerobot_envs.make_lerobot_env(TASK.name)
    obs, _ = env.reset(seed=2)
    assert obs["pixels"].shape == (64, 64, 2) and obs["pixels"].dtype == np.uint8
    batch = preprocess_observation({"pixels": obs["pixels"][None]})
    raw, _ = TASK.make_env().reset(seed=2)
    torch.testing.assert_close(batch["observation.image"][0], torch.from_numpy(raw).float() / 255)
    env.close()


def test_lerobot_07_sim_env_gives_unit_frames_and_admits_an_image_policy():
    """Through LeRobot 0.7's `make_env` (sim_settings, gym integration) the frames arrive as
    `observation.image` float (2, 64, 64) in [0, 1], the values 0.6's preprocessing made, and a
    checkpoint with that VISUAL input is admitted by lerobot-eval's check."""
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.envs import make_env
    from lerobot.envs.configs import EnvConfig
    from lerobot.envs.utils import validate_checkpoint

    from lerobot_drail.policies.bc.configuration_bc import BCConfig

    cfg = EnvConfig.get_choice_class(TASK.env_type)()
    vec = make_env(cfg, n_envs=1)[TASK.name][0]
    obs, _ = vec.reset(seed=2)
    raw, _ = TASK.make_env().reset(seed=2)
    image = obs["observation.image"][0]
    assert image.dtype == np.float32 and image.shape == (2, 64, 64)
    np.testing.assert_array_equal(image, raw.astype(np.float32) / np.float32(255))
    assert obs["observation.images.render"].dtype == np.uint8
    policy = BCConfig(
        input_features={"observation.image": PolicyFeature(FeatureType.VISUAL, (2, 64, 64))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (TASK.action_dim,))},
        device="cpu",
    )
    validate_checkpoint(vec.descriptor, policy, {})
    vec.close()


def test_batched_env_vector_tasks_unchanged():
    envs = BatchedEnv([get_task("maze").make_env() for _ in range(2)])
    obs = envs.reset(seed=0)
    assert obs.shape == (2, 6) and obs.dtype == np.float32
