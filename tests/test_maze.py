import numpy as np
import pytest

from lerobot_drail.tasks import UnknownTaskError, get_task, task_names
from lerobot_drail.tasks.maze import COVERAGES, MazeEnv, MazeExpert, coverage_cells, free_cells


def test_registry():
    assert "maze" in task_names()
    task = get_task("maze")
    assert (task.obs_dim, task.action_dim, task.horizon) == (6, 2, 400)
    with pytest.raises(UnknownTaskError, match="known tasks"):
        get_task("nope")


def test_coverage_subsets():
    assert len(free_cells()) == 26
    sizes = [len(coverage_cells(c)) for c in COVERAGES]
    assert sizes == [6, 13, 19, 26]
    for small, large in zip(COVERAGES, COVERAGES[1:], strict=False):
        assert set(coverage_cells(small)) <= set(coverage_cells(large))
    with pytest.raises(ValueError):
        coverage_cells(0.0)


def test_observation_layout_and_seeded_reset():
    env = MazeEnv()
    obs, info = env.reset(seed=3)
    assert obs.shape == (6,) and obs.dtype == np.float32 and info["is_success"] is False
    assert np.allclose(obs[4:6], env.goal)
    assert np.allclose(obs[2:4], 0.0)  # starts at rest
    again, _ = MazeEnv().reset(seed=3)
    assert np.array_equal(obs, again)
    other, _ = MazeEnv().reset(seed=4)
    assert not np.array_equal(obs, other)


def test_coverage_restricts_start_and_goal_cells():
    env = MazeEnv(coverage=0.25)
    allowed = set(coverage_cells(0.25))
    for seed in range(30):
        obs, _ = env.reset(seed=seed)
        start = tuple(int(v) for v in env.maze.cell_xy_to_rowcol(obs[:2]))
        goal = tuple(int(v) for v in env.maze.cell_xy_to_rowcol(obs[4:6]))
        assert start in allowed and goal in allowed and start != goal


def test_horizon_truncates():
    env = MazeEnv()
    env.reset(seed=0)
    for step in range(400):
        _, _, terminated, truncated, _ = env.step(np.zeros(2))
        assert not terminated
        assert truncated == (step == 399)


def test_expert_succeeds_and_success_ends_the_episode():
    env = MazeEnv(coverage=0.5)
    expert = MazeExpert(action_noise=0.5, seed=0)
    successes = 0
    for seed in range(10):
        obs, _ = env.reset(seed=seed)
        expert.reset(env, obs)
        for _ in range(400):
            obs, reward, terminated, truncated, info = env.step(expert.act(obs))
            if terminated or truncated:
                break
        if info["is_success"]:
            successes += 1
            assert terminated and reward == 1.0
            assert np.linalg.norm(obs[:2] - obs[4:6]) <= 0.5
    assert successes >= 9


def test_get_set_state_continues_exactly():
    env_a, env_b = MazeEnv(), MazeEnv()
    env_a.reset(seed=5)
    env_b.reset(seed=99)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(450, 2))
    for a in actions[:50]:
        env_a.step(a)
    env_b.set_state(env_a.get_state())
    for a in actions[50:]:
        out_a, out_b = env_a.step(a), env_b.step(a)
        assert np.array_equal(out_a[0], out_b[0]) and out_a[1:4] == out_b[1:4]
        if out_a[2] or out_a[3]:
            assert np.array_equal(env_a.reset()[0], env_b.reset()[0])
