import numpy as np
import pytest
from factories import assert_resumes_exactly

from lerobot_drail.tasks import get_task, task_names
from lerobot_drail.tasks.fetch import (
    SUCCESS_DISTANCE,
    FetchPickEnv,
    FetchPickExpert,
    FetchPushEnv,
    FetchPushExpert,
    goal_box,
    object_box,
)

ENVS = {"fetch_push": (FetchPushEnv, FetchPushExpert), "fetch_pick": (FetchPickEnv, FetchPickExpert)}


def _rollout(env, expert, seed):
    obs, _ = env.reset(seed=seed)
    expert.reset(env, obs)
    while True:
        obs, reward, terminated, truncated, info = env.step(expert.act(obs))
        if terminated or truncated:
            return obs, reward, terminated, truncated, info


def test_registry():
    assert {"fetch_push", "fetch_pick"} <= set(task_names())
    push, pick = get_task("fetch_push"), get_task("fetch_pick")
    assert (push.obs_dim, push.action_dim, push.horizon, push.default_episodes) == (16, 3, 60, 664)
    assert (pick.obs_dim, pick.action_dim, pick.horizon, pick.default_transitions) == (16, 4, 50, 10000)
    assert push.record_options == {"noise": 1.0}
    assert pick.record_options == {"noise": 1.0, "end_on_success": False}  # to the step limit
    for task in (push, pick):
        assert task.train_options == {"noise": 1.5}
        assert task.make_env().action_space.shape == (task.action_dim,)


@pytest.mark.parametrize("name", sorted(ENVS))
def test_observation_matches_gymnasium_robotics_dict(name):
    env = ENVS[name][0]()
    obs, info = env.reset(seed=3)
    assert obs.shape == (16,) and obs.dtype == np.float32 and info["is_success"] is False
    rng = np.random.default_rng(0)
    for _ in range(5):
        obs, *_ = env.step(rng.uniform(-1, 1, env.action_space.shape))
    full = env.fetch._get_obs()  # the underlying dict observation
    o = full["observation"]
    np.testing.assert_allclose(obs[0:3], o[0:3], atol=1e-6)  # gripper position
    np.testing.assert_allclose(obs[3:6], full["achieved_goal"], atol=1e-6)  # object position
    np.testing.assert_allclose(obs[6:9], o[3:6] - o[0:3], atol=1e-6)  # object relative to gripper
    np.testing.assert_allclose(obs[9:11], o[9:11], atol=1e-6)  # finger joints
    np.testing.assert_allclose(obs[11:13], o[11:13], atol=1e-6)  # object rotation, first 2
    np.testing.assert_allclose(obs[13:16], full["desired_goal"], atol=1e-6)
    again, _ = ENVS[name][0]().reset(seed=3)
    first, _ = env.reset(seed=3)
    assert np.array_equal(first, again)


def test_push_gripper_is_blocked_and_pick_gripper_moves():
    push = FetchPushEnv()
    push.reset(seed=0)
    for _ in range(5):
        obs, *_ = push.step(np.zeros(3))
    assert np.allclose(obs[9:11], 0.0, atol=1e-6)
    pick = FetchPickEnv()
    obs0, _ = pick.reset(seed=0)
    for _ in range(5):
        obs, *_ = pick.step(np.array([0.0, 0.0, 0.0, 1.0]))  # +1 opens
    assert obs[9:11].sum() > obs0[9:11].sum() + 0.01


@pytest.mark.parametrize("noise", [1.0, 1.5, 2.0])
def test_object_and_goal_sampled_in_scaled_boxes(noise):
    env = FetchPickEnv(noise=noise)
    base = env.fetch.initial_gripper_xpos
    objs, goals = [], []
    for seed in range(150):
        obs, _ = env.reset(seed=seed)
        objs.append(obs[3:5] - base[:2])
        goals.append(obs[13:15] - base[:2])
        assert obs[15] == pytest.approx(env.fetch.height_offset + 0.15)
    for points, (low, high) in ((np.array(objs), object_box(noise)), (np.array(goals), goal_box(noise))):
        assert np.all(points >= low - 1e-6) and np.all(points <= high + 1e-6)
        span = high - low
        # Covers the box: extremes within 10 % of its edges.
        assert np.all(points.min(0) < low + 0.1 * span) and np.all(points.max(0) > high - 0.1 * span)
    np.testing.assert_allclose(object_box(noise)[1] - object_box(noise)[0], [0.1 * noise, 0.04 * noise])
    push = FetchPushEnv(noise=noise)
    obs, _ = push.reset(seed=0)
    assert obs[15] == pytest.approx(push.fetch.height_offset)  # Push goals lie on the table


def test_pick_expert_holds_the_block_at_the_goal_to_the_step_limit():
    """The original's script: open 3 cm above the block, close by -0.005 on it, carry the block
    to the goal, then hold still; recorded without the end on success, it keeps the block at
    the goal to the last step."""
    env, expert = FetchPickEnv(noise=1.0, end_on_success=False), FetchPickExpert(seed=0)
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        expert.reset(env, obs)
        grippers, successes = [], []
        for _ in range(env.horizon):
            action = expert.act(obs)
            obs, reward, terminated, truncated, info = env.step(action)
            grippers.append(action[3])
            successes.append(info["is_success"])
            assert not terminated
        assert truncated and successes[-1] and expert.phase == 3
        first = successes.index(True)
        assert 0 < first < env.horizon - 1 and all(successes[first:])
        assert set(grippers) == {np.float32(0.05), np.float32(-0.005)} and grippers[0] == np.float32(0.05)
        np.testing.assert_array_equal(action[:3], 0.0)  # held still at the end


@pytest.mark.parametrize("name", sorted(ENVS))
def test_expert_succeeds_and_success_ends_the_episode(name):
    env_cls, expert_cls = ENVS[name]
    env, expert = env_cls(noise=1.0), expert_cls(seed=0)
    for seed in range(4):
        obs, reward, terminated, truncated, info = _rollout(env, expert, seed)
        assert info["is_success"] and terminated and not truncated and reward == 1.0
        assert np.linalg.norm(obs[3:6] - obs[13:16]) < SUCCESS_DISTANCE
        assert env.elapsed_steps < env.horizon


def test_random_policy_truncates_at_horizon():
    env = FetchPushEnv()
    env.reset(seed=1)
    for t in range(60):
        _, _, terminated, truncated, info = env.step(np.zeros(3))
        assert not terminated and not info["is_success"]
        assert truncated == (t == 59)


@pytest.mark.parametrize("name", sorted(ENVS))
def test_get_set_state_continues_exactly(name):
    env_cls = ENVS[name][0]
    assert assert_resumes_exactly(lambda: env_cls(noise=1.5), 130) >= 1


def test_record_round_trip(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_drail.data.load import load_expert_transitions
    from lerobot_drail.data.record import record_expert_dataset

    task = get_task("fetch_pick")
    root = tmp_path / "fetch_pick_expert"
    summary = record_expert_dataset(task, root, "test/fetch_pick_expert", n_episodes=2, seed=7)
    assert summary.n_episodes == 2 and summary.options == {"noise": 1.0, "end_on_success": False}
    # Replay the same seeded episodes independently of the recorder.
    env, expert = FetchPickEnv(noise=1.0, end_on_success=False), FetchPickExpert(seed=7)
    obs_rows, act_rows = [], []
    for k in range(summary.attempts):
        obs, _ = env.reset(seed=7 + k)
        expert.reset(env, obs)
        ep_obs, ep_act = [], []
        while True:
            a = expert.act(obs)
            ep_obs.append(obs)
            ep_act.append(a)
            obs, _, terminated, truncated, info = env.step(a)
            if terminated or truncated:
                break
        if info["is_success"]:
            obs_rows += ep_obs
            act_rows += ep_act
    ds = LeRobotDataset("test/fetch_pick_expert", root=root)
    assert ds.num_episodes == 2 and len(ds) == len(obs_rows) == summary.n_frames == 2 * task.horizon
    assert ds.features["observation.state"]["names"] == list(task.obs_names)
    data = load_expert_transitions(root, task=task, trim_at_success=False)
    np.testing.assert_array_equal(data.obs.numpy(), np.stack(obs_rows))
    np.testing.assert_array_equal(data.actions.numpy(), np.stack(act_rows))
    card = (root / "README.md").read_text()
    assert "--task=fetch_pick" in card and "--noise=1.0" in card and "Noise level 1.0" in card
    assert "{" not in card.split("## Regenerate")[0].split("---", 2)[2]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--task=maze", "--noise=1.5"], "--noise applies to the tasks with a noise level"),
        (["--task=fetch_push", "--noise=0"], "noise must be positive, got 0"),
        (["--task=fetch_push", "--coverage=0.5"], "--coverage applies to the maze task only"),
    ],
)
def test_convert_cli_noise_option(tmp_path, capsys, args, message):
    from lerobot_drail.scripts import convert

    with pytest.raises(SystemExit) as e:
        convert.main([f"--root={tmp_path / 'out'}", *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code == 2 and len(err) == 1 and err[0].startswith("error: ") and message in err[0]
    assert list(tmp_path.iterdir()) == []


def test_convert_cli_records_at_a_noise_level(tmp_path, capsys):
    from lerobot_drail.data.load import load_expert_transitions
    from lerobot_drail.scripts import convert

    root = tmp_path / "push"
    convert.main([f"--root={root}", "--task=fetch_push", "--noise=2.0", "--n_episodes=1", "--seed=3"])
    assert "noise=2.0" in capsys.readouterr().out
    obs = load_expert_transitions(root).obs.numpy()
    env = FetchPushEnv(noise=2.0)
    first, _ = env.reset(seed=3)
    np.testing.assert_array_equal(obs[0], first)
    assert "--noise=2.0" in (root / "README.md").read_text()


@pytest.mark.parametrize(
    ("name", "action_noise", "end_on_success"),
    [("fetch_push", 0.3, True), ("fetch_pick", 0.05, True), ("fetch_pick", 0.05, False)],
)
def test_lean_batched_env_matches_the_gymnasium_envs_bit_for_bit(name, action_noise, end_on_success):
    import json

    from lerobot_drail.tasks.base import BatchedEnv
    from lerobot_drail.tasks.fetch import FetchBatchedEnv

    task, n, options = get_task(name), 4, {"end_on_success": end_on_success}
    lean = task.make_batched_env(n, **options)
    assert isinstance(lean, FetchBatchedEnv)
    generic = BatchedEnv([task.build_env(options) for _ in range(n)])
    # Noisy experts: many episodes end on success, others run to the horizon.
    experts = [ENVS[name][1](action_noise=action_noise, seed=i) for i in range(n)]
    obs = lean.reset(seed=3)
    assert np.array_equal(obs, generic.reset(seed=3))
    for i, expert in enumerate(experts):
        expert.reset(lean.envs[i], obs[i])
    successes = truncations = reached = 0
    for step in range(400):
        actions = np.stack([expert.act(o) for expert, o in zip(experts, obs, strict=True)])
        a, b = lean.step(actions), generic.step(actions)
        for field in ("obs", "reward", "terminated", "truncated", "success", "final_obs"):
            assert np.array_equal(getattr(a, field), getattr(b, field)), (step, field)
        obs = a.obs
        for i in np.flatnonzero(a.terminated | a.truncated):
            experts[i].reset(lean.envs[i], obs[i])
        successes += int(a.terminated.sum())
        reached += int(a.success.sum())
        truncations += int(a.truncated.sum())
        if step == 200:  # states cross over both ways and continue exactly
            state_a, state_b = (json.loads(json.dumps(r.get_state())) for r in (lean, generic))
            assert state_a == state_b
            lean = task.make_batched_env(n, **options)
            generic = BatchedEnv([task.build_env(options) for _ in range(n)])
            assert np.array_equal(lean.set_state(state_b), generic.set_state(state_a))
    assert truncations > 5, truncations
    if end_on_success:
        assert successes > 5, successes
    else:  # successes do not end episodes: every one runs to the horizon
        assert successes == 0 and truncations == 400 * n // task.horizon and reached > 5
