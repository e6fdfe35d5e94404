import json
import tempfile

import numpy as np
import pytest

from lerobot_drail.data.record import keeps_episode, rollout
from lerobot_drail.tasks import UnknownTaskError, get_task, task_names
from lerobot_drail.tasks.maze import (
    COVERAGES,
    LOCATION_OFFSET,
    MAZE,
    MazeEnv,
    MazeExpert,
    coverage_subsets,
    free_cells,
    locations,
    shortest_path,
)

# The original's subsets at coverage 0.5 (method-facts section 8), (row, col) of the map.
STARTS_50 = {
    (1, 6),
    (2, 1),
    (2, 2),
    (2, 5),
    (2, 6),
    (3, 4),
    (4, 1),
    (4, 6),
    (5, 3),
    (5, 6),
    (6, 2),
    (6, 3),
    (6, 6),
}
GOALS_50 = {
    (1, 1),
    (2, 1),
    (2, 2),
    (3, 3),
    (3, 4),
    (4, 2),
    (4, 4),
    (5, 1),
    (5, 4),
    (6, 1),
    (6, 2),
    (6, 3),
    (6, 6),
}


def test_registry():
    assert "maze" in task_names()
    task = get_task("maze")
    assert (task.obs_dim, task.action_dim, task.horizon) == (6, 2, 400)
    assert not task.trims_demos_at_success  # the original's learners use the demonstrations whole
    with pytest.raises(UnknownTaskError, match="known tasks"):
        get_task("nope")


def test_coverage_subsets_are_the_originals():
    assert len(free_cells()) == 26 and locations()[-1] == (6, 6) and len(set(locations())) == 26
    starts, goals = coverage_subsets(0.5)
    assert set(starts) == STARTS_50 and set(goals) == GOALS_50
    sizes = [tuple(len(s) for s in coverage_subsets(c)) for c in COVERAGES]
    assert sizes == [(6, 6), (13, 13), (19, 19), (26, 26)]
    # The same two shuffles at every level: lower coverages are prefixes of higher ones.
    for small, large in zip(COVERAGES, COVERAGES[1:], strict=False):
        for sub_small, sub_large in zip(coverage_subsets(small), coverage_subsets(large), strict=True):
            assert sub_small == sub_large[: len(sub_small)]
    assert set(coverage_subsets(1.0)[0]) == set(free_cells())
    # The listed prefixes of the two shuffles at 0.25 and 0.75 (from RandomState(123)).
    assert coverage_subsets(0.25) == (
        [(6, 2), (2, 2), (2, 5), (2, 6), (6, 3), (3, 4)],
        [(4, 4), (6, 6), (6, 3), (6, 2), (4, 2), (2, 1)],
    )
    assert coverage_subsets(0.75)[0][13:] == [(4, 4), (6, 1), (3, 2), (4, 5), (1, 1), (1, 2)]
    assert coverage_subsets(0.75)[1][13:] == [(5, 6), (2, 6), (4, 1), (5, 3), (1, 5), (1, 2)]
    with pytest.raises(ValueError):
        coverage_subsets(0.0)


def test_reset_noise_matches_the_original():
    env = MazeEnv(coverage=0.5)
    offsets, goal_offsets, velocities, starts, goals = [], [], [], set(), set()
    for seed in range(400):
        obs, info = env.reset(seed=seed)
        assert obs.shape == (6,) and obs.dtype == np.float32 and info["is_success"] is False
        start, goal = env.cell_of(obs[:2]), env.cell_of(obs[4:6])
        starts.add(start)
        goals.add(goal)
        offsets.append(obs[:2] - env.location_point(start))
        goal_offsets.append(obs[4:6] - env.location_point(goal))
        velocities.append(obs[2:4])
    assert starts == STARTS_50 and goals == GOALS_50
    offsets, goal_offsets, velocities = map(np.asarray, (offsets, goal_offsets, velocities))
    for noise in (offsets, goal_offsets):  # U(-0.1, 0.1) per axis around the location's point
        assert np.abs(noise).max() <= 0.1 + 1e-6 and np.abs(noise).max() > 0.09
        assert np.allclose(noise.mean(0), 0, atol=0.01) and np.allclose(
            noise.std(0), 0.2 / 12**0.5, atol=0.01
        )
    assert np.allclose(velocities.mean(0), 0, atol=0.02) and np.allclose(velocities.std(0), 0.1, atol=0.01)
    # A location's point is 0.2 off the cell centre towards +row (-y) and +col (+x).
    centre = env.maze.cell_rowcol_to_xy(np.array([2, 1]))
    assert np.allclose(env.location_point((2, 1)) - centre, [LOCATION_OFFSET, -LOCATION_OFFSET])
    again, _ = MazeEnv(coverage=0.5).reset(seed=3)
    assert np.array_equal(env.reset(seed=3)[0], again)


def test_start_and_goal_are_drawn_independently():
    env = MazeEnv(coverage=1.0)
    same = sum(env.cell_of(o[:2]) == env.cell_of(o[4:6]) for o in (env.reset(seed=s)[0] for s in range(1300)))
    assert 20 <= same <= 80  # 1/26 of 1300 episodes = 50


def test_horizon_truncates():
    env = MazeEnv()
    env.reset(seed=0, options={"reset_cell": (1, 1), "goal_cell": (6, 6)})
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


def test_expert_waypoints_are_jittered_towards_the_centre():
    env = MazeEnv()
    obs, _ = env.reset(seed=0, options={"reset_cell": (1, 1), "goal_cell": (6, 6)})
    expert = MazeExpert(seed=0)
    expert.reset(env, obs)
    assert len(expert.waypoints) > 5
    for waypoint in expert.waypoints[:-1]:
        cell = env.cell_of(waypoint)
        off = waypoint - env.maze.cell_rowcol_to_xy(np.asarray(cell))
        # point - U(0, 1) * 0.2 per axis: between the cell centre and its location point
        assert 0 <= off[0] <= 0.2 and -0.2 <= off[1] <= 0
    assert np.array_equal(expert.waypoints[-1], env.location_point((6, 6)))  # the goal cell's point


def _q_iteration_path(start, goal):
    """The original planner, re-derived: tabular Q-iteration (50 sweeps, discount 0.99, reward 1
    on the goal cell, deterministic moves, a blocked move stays put) over the actions
    (stay, column - 1, column + 1, row - 1, row + 1), then the greedy rollout with numpy's argmax
    (the first of equal values)."""
    free = free_cells()
    index = {c: k for k, c in enumerate(free)}
    moves = [(0, 0), (0, -1), (0, 1), (-1, 0), (1, 0)]

    def moved(c, m):
        n = (c[0] + m[0], c[1] + m[1])
        return n if n in index else c

    successor = np.array([[index[moved(c, m)] for m in moves] for c in free])
    reward = np.array([[float(c == goal)] for c in free])
    q = np.zeros((len(free), len(moves)))
    for _ in range(50):
        q = reward + 0.99 * q.max(axis=1)[successor]
    path, s = [start], index[start]
    while free[s] != goal or len(path) == 1:
        s = successor[s, int(np.argmax(q[s]))]
        path.append(free[s])
    return path if start != goal else [goal]


def test_planner_takes_the_original_q_iteration_path():
    # Among equally short next cells the original's argmax takes the first of its action order:
    # column - 1, column + 1, row - 1, row + 1 (was: the lowest (row, col), i.e. row - 1 first).
    assert shortest_path((2, 2), (1, 1)) == [(2, 2), (2, 1), (1, 1)]
    cells = free_cells()
    for goal in cells:
        for start in cells:
            assert shortest_path(start, goal) == _q_iteration_path(start, goal), (start, goal)


def test_controller_clips_before_the_noise():
    # The original's controller clips 10 (w - p) - v to [-1, 1]; the script then adds the noise
    # and clips again: far from the waypoint the mean force is about 0.8, not 1.
    env = MazeEnv()
    obs, _ = env.reset(seed=0, options={"reset_cell": (1, 1), "goal_cell": (6, 6)})
    expert = MazeExpert(action_noise=0.5, seed=0)
    expert.reset(env, obs)
    obs = obs.copy()
    obs[2:4] = (-3.0, -3.0)  # moving fast away from the waypoint: the PD action is far outside [-1, 1]
    pd = expert.kp * (expert.waypoints[0] - obs[:2]) - expert.kd * obs[2:4]
    assert np.all(np.abs(pd) > 2)
    expert.rng = np.random.default_rng(5)  # both noise draws negative: -0.40, -0.66
    noise = np.random.default_rng(5).normal(0.0, 0.5, 2)
    expected = np.clip(np.clip(pd, -1, 1) + noise, -1, 1).astype(np.float32)
    assert np.array_equal(expert.act(obs), expected)


def test_waypoint_advances_after_the_action():
    # Within 0.1 of the current waypoint, the action still aims at it; the next step aims at the
    # next one (one waypoint per step), as the original's controller.
    env = MazeEnv()
    obs, _ = env.reset(seed=0, options={"reset_cell": (1, 1), "goal_cell": (6, 6)})
    expert = MazeExpert(action_noise=0.0, seed=0)
    expert.reset(env, obs)
    first, second = expert.waypoints[0].copy(), expert.waypoints[1].copy()
    for _ in range(2):  # two calls so that the ball "moved" less than 0.1 since the last one
        near = obs.copy()
        near[:2], near[2:4] = first + 0.05, 0.0
        expert._prev_pos = near[:2].astype(np.float64)
        action = expert.act(near)
        expected = np.clip(expert.kp * (first - near[:2].astype(np.float64)), -1, 1)
        assert np.allclose(action, expected)
        assert expert.index == 1
        expert.index = 0
    expert.index = 1
    action = expert.act(near)
    assert np.allclose(action, np.clip(expert.kp * (second - near[:2].astype(np.float64)), -1, 1))


def test_a_demonstration_ends_with_the_step_taken_at_the_goal():
    # The original's controller says "done" on the observation it acts on; that step is executed
    # and recorded, then the demonstration ends: only the last recorded observation lies within
    # 0.1 of the goal cell's point.
    task = MAZE
    env = task.make_env(**task.record_options)
    expert = task.make_expert(seed=0)
    for seed in range(8):
        episode = rollout(task, env, expert, seed)
        if not keeps_episode(task, episode):
            continue
        goal_point = env.location_point(env.cell_of(episode.obs[0, 4:6]))
        dist = np.linalg.norm(episode.obs[:, :2].astype(np.float64) - goal_point, axis=1)
        assert dist[-1] < 0.1
        assert np.all(dist[1:-1] >= 0.1)
        assert expert.ends_episode()


def test_recorded_demonstrations_follow_the_original_protocol():
    task = MAZE
    env = task.make_env(**task.record_options)
    expert = task.make_expert(seed=0)
    kept, lengths, cells, settling = 0, [], set(), []
    for seed in range(60):
        episode = rollout(task, env, expert, seed)
        assert len(episode) <= 600
        if episode.success.any():
            settling.append(len(episode) - int(np.argmax(episode.success)))
        if keeps_episode(task, episode):
            kept += 1
            lengths.append(len(episode))
            cells |= {env.cell_of(o[:2]) for o in episode.obs}
            # Ended by the expert within 0.1 of the goal cell's point, inside the success radius.
            assert episode.success[-1]
        else:
            assert len(episode) <= 75 or not episode.success[-1]
    assert 0.7 <= kept / 60 <= 0.95  # the original keeps 84 %
    assert min(lengths) > 75
    assert 140 <= np.mean(lengths) <= 220  # the original: 185 per demonstration
    assert 6 <= np.mean(settling) <= 16  # keeps moving inside the radius (~11 steps)
    assert len(cells) >= 20  # the original's 100 demonstrations visit 24 of the 26 cells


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


def test_restore_while_touching_a_wall_is_exact():
    """The saved state is MuJoCo's full integration state (warm start included), so a ball
    pressed against a wall continues bit for bit in float64 (qpos, qvel and time alone drift
    in about half of these trials)."""
    for trial in range(20):
        env_a, env_b = MazeEnv(), MazeEnv()
        env_a.reset(seed=trial, options={"reset_cell": (1, 1), "goal_cell": (6, 6)})
        env_b.reset(seed=1000 + trial)
        rng = np.random.default_rng(trial)
        data_a, data_b = env_a.maze_env.point_env.data, env_b.maze_env.point_env.data
        steps = 0
        while not (data_a.ncon > 0 and steps > 30 + trial):  # pushed into the top-left corner
            env_a.step(np.array([-1.0, 1.0]) + rng.normal(0, 0.3, 2))
            steps += 1
        env_b.set_state(env_a.get_state())
        for action in rng.uniform(-1, 1, size=(100, 2)):
            assert np.array_equal(env_a.step(action)[0], env_b.step(action)[0])
            assert np.array_equal(data_a.qpos, data_b.qpos) and np.array_equal(data_a.qvel, data_b.qvel)


def test_breakdown_rebuilds_each_episode_from_its_seed(tmp_path):
    import importlib.util
    from pathlib import Path

    import torch

    from lerobot_drail.runs.evaluation import evaluate_policy

    spec = importlib.util.spec_from_file_location(
        "maze_breakdown", Path(__file__).parents[1] / "scripts" / "maze_breakdown.py"
    )
    maze_breakdown = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(maze_breakdown)

    class ZeroPolicy:
        def reset(self) -> None:
            pass

        def select_action(self, batch):
            return torch.zeros(batch["observation.state"].shape[0], 2)

    info = evaluate_policy(ZeroPolicy(), MAZE, n_episodes=80, seed=1000, n_envs=8)
    rows = maze_breakdown.episode_cells(info)
    result = maze_breakdown.breakdown(rows, coverage=0.5)
    assert result["overall"]["n"] == 80
    assert sum(g["n"] for g in result["by_demonstrated_cells"].values()) == 80
    by_path = result["by_path_length"]
    assert sum(g["n"] for g in by_path.values()) == 80
    # Standing still always succeeds when start and goal share a cell (within 0.28 < 0.5), at
    # most by drifting into a neighbouring cell's goal, and never farther.
    assert by_path["0"]["n"] > 0 and by_path["0"]["pc_success"] == 100.0
    assert by_path["1-3"]["pc_success"] < 10
    assert all(g["pc_success"] in (0.0, None) for k, g in by_path.items() if k in ("4-6", "7-9", "10+"))
    assert "| neither demonstrated |" in maze_breakdown.markdown(result, "eval_info.json")
    # A sweep folder: each finished run's final evaluation (`last`, or a reduced folder's latest
    # checkpoint), one row per run and one per method.
    sweep = tmp_path / "sweep"
    for folder in (
        "drail/seed1/checkpoints/000000100",
        "drail/seed2/checkpoints/last",
        "gail/seed1/checkpoints/last",
    ):
        (sweep / "maze" / folder).mkdir(parents=True)
        (sweep / "maze" / folder / "eval_info.json").write_text(json.dumps(info))
    (sweep / "maze" / "bc" / "seed1" / "checkpoints" / "000000100").mkdir(parents=True)  # unfinished
    paths = maze_breakdown.sweep_evaluations(sweep)
    labels = [maze_breakdown.run_label(p) for p in paths]
    assert labels == ["drail/seed1", "drail/seed2", "gail/seed1"]
    table = maze_breakdown.table_markdown([(label, result) for label in labels], str(sweep))
    overall = f"{result['overall']['pc_success']:.1f}"
    assert f"| drail/seed2 | 80 | {overall} |" in table and f"| drail | 2 | {overall} |" in table
    assert f"| gail | 1 | {overall} |" in table


def _greedy_actions(obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Towards the goal with noise: many successes, wall contacts and timeouts."""
    return np.clip(
        2.0 * (obs[:, 4:6] - obs[:, :2]) - 0.5 * obs[:, 2:4] + rng.normal(0, 0.7, (len(obs), 2)), -1, 1
    )


def test_lean_batched_env_matches_the_gymnasium_envs_bit_for_bit():
    from lerobot_drail.tasks.base import BatchedEnv
    from lerobot_drail.tasks.maze import MazeBatchedEnv

    lean = MAZE.make_batched_env(8)
    assert isinstance(lean, MazeBatchedEnv)
    generic = BatchedEnv([MAZE.make_env(**MAZE.train_options) for _ in range(8)])
    assert np.array_equal(lean.reset(seed=11), generic.reset(seed=11))
    rng = np.random.default_rng(0)
    obs = lean._obs.copy()
    ends = successes = 0
    for step in range(1500):
        actions = _greedy_actions(obs, rng).astype(np.float32)
        a, b = lean.step(actions), generic.step(actions)
        for field in ("obs", "reward", "terminated", "truncated", "success", "final_obs"):
            assert np.array_equal(getattr(a, field), getattr(b, field)), (step, field)
        ends += int((a.terminated | a.truncated).sum())
        successes += int(a.terminated.sum())
        obs = a.obs
        if step == 700:  # the lean runner's state continues exactly in a generic runner, and back
            restored = BatchedEnv([MAZE.make_env(**MAZE.train_options) for _ in range(8)])
            assert np.array_equal(restored.set_state(lean.get_state()), obs)
            generic = restored
    assert successes > 20 and ends > successes  # episode ends of both kinds were compared
    assert json_round_trip(lean.get_state()) == json_round_trip(generic.get_state())


def json_round_trip(value):
    import json

    return json.loads(json.dumps(value))


def test_env_leaves_no_model_file_in_the_temp_folder(tmp_path, monkeypatch):
    """gymnasium-robotics 1.4.2 writes each maze's model to `<tmp>/ant_maze<time>.xml` and keeps
    it; the env removes it once MuJoCo has loaded it, and still runs."""
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    env = MazeEnv()
    assert list(tmp_path.iterdir()) == []
    env.reset(seed=0)
    for _ in range(3):
        env.step(env.action_space.sample())
    env.close()
