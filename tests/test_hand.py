import gymnasium as gym
import mujoco
import numpy as np
import pytest
from factories import assert_lerobot_env_config, assert_resumes_exactly

from lerobot_drail.tasks import get_task, task_names
from lerobot_drail.tasks.hand import (
    SUCCESS_BONUS,
    SUCCESS_ROTATION,
    HandRotateEnv,
    initial_range,
    position_std,
    rotation_error,
    target_range,
    z_angle,
    z_quat,
)

TASK = get_task("hand_rotate")


def _copy_sim(src: HandRotateEnv, dst_hand) -> None:
    """Put gymnasium-robotics env `dst_hand` in the exact simulator state and goal of `src`."""
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.empty(mujoco.mj_stateSize(src.hand.model, spec))
    mujoco.mj_getState(src.hand.model, src.hand.data, state, spec)
    mujoco.mj_setState(dst_hand.model, dst_hand.data, state, spec)
    mujoco.mj_forward(dst_hand.model, dst_hand.data)
    dst_hand.goal = src.goal.copy()


def test_registry():
    assert "hand_rotate" in task_names()
    assert (TASK.obs_dim, TASK.action_dim, TASK.horizon, TASK.fps) == (68, 20, 50, 25)
    assert (TASK.env_type, TASK.gym_id, TASK.robot_type) == (
        "drail_hand_rotate",
        "lerobot_drail/HandRotate-v0",
        "shadow_hand",
    )
    assert TASK.record_options == {"noise": 1.0} and TASK.train_options == {"noise": 1.5}
    assert TASK.default_transitions == 10000 and TASK.make_expert is not None and TASK.success_metric
    env = TASK.make_env()
    assert env.action_space.shape == (20,) and env.observation_space.shape == (68,)
    assert env.horizon == 50 and env.hand.dt == pytest.approx(1 / TASK.fps)
    model = env.hand.model
    joints = [n.removeprefix("robot0:") for n in env.hand._model_names.joint_names if n.startswith("robot")]
    assert [n.removeprefix("qpos_") for n in TASK.obs_names[:24]] == joints
    assert [n.removeprefix("qvel_") for n in TASK.obs_names[24:48]] == joints
    actuators = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(model.nu)]
    assert [f"robot0:{n}" for n in TASK.action_names] == actuators


def test_observation_and_steps_match_gymnasium_robotics():
    env = HandRotateEnv(noise=1.5)
    obs, info = env.reset(seed=3)
    assert obs.shape == (68,) and obs.dtype == np.float32 and info["is_success"] is False
    reference = gym.make("HandManipulateBlockRotateZDense-v1").unwrapped
    reference.reset(seed=0)
    _copy_sim(env, reference)
    rng = np.random.default_rng(0)
    for _ in range(8):
        action = rng.uniform(-1, 1, 20).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        full, ref_reward, _, _, ref_info = reference.step(action)
        # Our direct MuJoCo stepping is gymnasium-robotics' step, bit for bit.
        np.testing.assert_array_equal(obs[:61], full["observation"].astype(np.float32))
        np.testing.assert_array_equal(obs[61:64], 0.0)  # the ignored target position
        np.testing.assert_array_equal(obs[64:68], full["desired_goal"][3:].astype(np.float32))
        np.testing.assert_array_equal(full["desired_goal"], env.goal)
        # Dense reward: minus the rotation error (gymnasium-robotics' dense reward here), plus the bonus.
        assert reward == pytest.approx(ref_reward + SUCCESS_BONUS * info["is_success"], abs=1e-9)
        assert info["is_success"] == bool(ref_info["is_success"]) == terminated
        assert env.rotation_error() == pytest.approx(float(rotation_error(obs[57:61], obs[64:68])), abs=1e-5)
        assert not truncated
    # The layout of the underlying dict observation itself.
    full = env.hand._get_obs()
    np.testing.assert_array_equal(obs[54:61], full["achieved_goal"].astype(np.float32))
    np.testing.assert_array_equal(obs[:61], full["observation"].astype(np.float32))


def test_reset_is_seeded():
    a, b = HandRotateEnv(), HandRotateEnv()
    first, _ = a.reset(seed=11)
    for _ in range(5):
        a.step(np.ones(20))
    np.testing.assert_array_equal(a.reset(seed=11)[0], first)  # a used env repeats the episode
    np.testing.assert_array_equal(b.reset(seed=11)[0], first)
    assert not np.array_equal(b.reset(seed=12)[0], first)


@pytest.mark.parametrize("noise", [1.0, 2.0])
def test_initial_and_target_rotations_in_fixed_ranges(noise):
    # As in the authors' code the noise level does not change the rotation ranges.
    env = HandRotateEnv(noise=noise)
    drawn, settled, targets = [], [], []
    for seed in range(80):
        obs, _ = env.reset(seed=seed)
        drawn.append(env.hand.initial_angle)
        settled.append(z_angle(obs[57:61]))
        targets.append(z_angle(obs[64:68].astype(np.float64)))
        assert targets[-1] == pytest.approx(env.hand.target_angle, abs=1e-6)
        np.testing.assert_allclose(obs[64:68], z_quat(env.hand.target_angle), atol=1e-7)
    for values, (low, high) in ((drawn, initial_range(noise)), (targets, target_range(noise))):
        values = np.array(values)
        assert np.all(values >= low - 1e-6) and np.all(values <= high + 1e-6)
        span = high - low
        assert values.min() < low + 0.1 * span and values.max() > high - 0.1 * span
    # The block starts near its drawn rotation (the hand settles for 10 steps first).
    assert np.abs(np.array(settled) - np.array(drawn)).max() < 0.3
    assert initial_range(noise) == pytest.approx((-np.pi / 12, np.pi / 12))
    assert target_range(noise) == pytest.approx((np.pi / 3, 2 * np.pi / 3))


def test_noise_scales_only_the_position_jitter(monkeypatch):
    # The authors' code multiplies only the N(0, 0.005^2) position jitter by the noise ratio.
    assert position_std(1.0) == pytest.approx(0.005) and position_std(2.0) == pytest.approx(0.01)
    envs = {noise: HandRotateEnv(noise=noise) for noise in (1.0, 2.0)}
    utils = envs[1.0].hand._utils
    original, drawn = utils.set_joint_qpos, []

    def record(model, data, name, value):
        if name == "object:joint":
            drawn.append(np.array(value, dtype=np.float64))
        return original(model, data, name, value)

    monkeypatch.setattr(utils, "set_joint_qpos", record)
    rest = envs[1.0].hand._object_qpos[:3].copy()
    for seed in range(10):
        offsets, angles = {}, {}
        for noise, env in envs.items():
            drawn.clear()
            env.reset(seed=seed)
            offsets[noise] = drawn[0][:3] - rest
            angles[noise] = (env.hand.initial_angle, env.hand.target_angle)
        assert angles[1.0] == angles[2.0]  # same seed: the same rotations at both levels
        np.testing.assert_allclose(offsets[2.0], 2.0 * offsets[1.0], rtol=1e-9, atol=1e-12)
        assert np.abs(offsets[1.0]).max() > 0


@pytest.mark.parametrize("noise", [0, -1.0, float("nan"), float("inf")])
def test_noise_out_of_range_is_rejected(noise):
    with pytest.raises(ValueError, match=r"noise must be a finite number > 0"):
        HandRotateEnv(noise=noise)


def test_rotation_error():
    assert rotation_error(z_quat(0.3), z_quat(1.0)) == pytest.approx(0.7)
    assert rotation_error(z_quat(0.3), -z_quat(1.0)) == pytest.approx(0.7)  # q and -q: same orientation
    tilt = np.array([np.cos(0.1), np.sin(0.1), 0.0, 0.0])  # 0.2 rad about x
    assert rotation_error(tilt, z_quat(0.0)) == pytest.approx(0.2)


def test_block_at_target_succeeds_and_ends_the_episode():
    env = HandRotateEnv(noise=1.0)
    env.reset(seed=4)
    hand = env.hand
    adr = hand.model.jnt_qposadr[mujoco.mj_name2id(hand.model, mujoco.mjtObj.mjOBJ_JOINT, "object:joint")]
    hand.data.qpos[adr + 3 : adr + 7] = env.goal[3:]  # turn the block in place to the target
    mujoco.mj_forward(hand.model, hand.data)
    obs, reward, terminated, truncated, info = env.step(np.zeros(20))
    error = rotation_error(obs[57:61].astype(np.float64), env.goal[3:])
    assert error < SUCCESS_ROTATION
    assert info["is_success"] and terminated and not truncated
    assert reward == pytest.approx(SUCCESS_BONUS - env.rotation_error())


def test_neutral_hand_truncates_at_horizon_without_success():
    env = HandRotateEnv(noise=1.0)
    env.reset(seed=1)
    for t in range(50):
        _, reward, terminated, truncated, info = env.step(np.zeros(20))
        assert not terminated and not info["is_success"] and reward < -SUCCESS_ROTATION
        assert truncated == (t == 49)


def test_get_set_state_continues_exactly():
    assert assert_resumes_exactly(lambda: HandRotateEnv(noise=1.5), 75) >= 1


def test_gym_id_and_env_config():
    assert_lerobot_env_config(TASK, noise=1.5)
