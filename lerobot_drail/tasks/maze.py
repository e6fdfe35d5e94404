"""Maze: gymnasium-robotics PointMaze on the medium layout (D4RL maze2d-medium), episodic.

Observation (6): x, y, vx, vy, goal x, goal y. Action (2): force on x and y in [-1, 1].
Horizon 400; success when the ball is within 0.5 of the goal, which ends the episode.
Start and goal are drawn from distinct free cells of an allowed subset (expert coverage)
with PointMaze's uniform +-0.25 jitter inside each cell.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium_robotics.envs.maze.maps import MEDIUM_MAZE
from gymnasium_robotics.envs.maze.point_maze import PointMazeEnv

from lerobot_drail.tasks.base import TaskEnv
from lerobot_drail.tasks.registry import TaskSpec, register_task

DESCRIPTION = "Maze (PointMaze medium): move the ball to the goal"
SUCCESS_DISTANCE = 0.5
HORIZON = 400
COVERAGES = (0.25, 0.5, 0.75, 1.0)

Cell = tuple[int, int]


def free_cells(maze_map: list[list[int]] = MEDIUM_MAZE) -> list[Cell]:
    return [(i, j) for i, row in enumerate(maze_map) for j, v in enumerate(row) if v != 1]


def _neighbours(cell: Cell, free: set[Cell]) -> list[Cell]:
    i, j = cell
    return [c for c in ((i - 1, j), (i + 1, j), (i, j - 1), (i, j + 1)) if c in free]


def grid_distances(target: Cell, maze_map: list[list[int]] = MEDIUM_MAZE) -> dict[Cell, int]:
    """Shortest 4-connected path length from every free cell to `target` (value iteration on
    a unit-cost grid, i.e. breadth-first search)."""
    free = set(free_cells(maze_map))
    dist = {target: 0}
    queue = deque([target])
    while queue:
        cell = queue.popleft()
        for nxt in _neighbours(cell, free):
            if nxt not in dist:
                dist[nxt] = dist[cell] + 1
                queue.append(nxt)
    return dist


def coverage_cells(coverage: float, maze_map: list[list[int]] = MEDIUM_MAZE) -> list[Cell]:
    """The fixed cell subset of an expert coverage level.

    Free cells are ordered by grid distance from the top-left free cell (ties by row, then
    column) and the first floor(coverage * n_free) are kept: 6/13/19/26 of the 26 cells for
    25/50/75/100 %. The subset is a connected region, so lower coverage means demonstrations
    that never visit the far part of the maze.
    """
    if not 0 < coverage <= 1:
        raise ValueError(f"coverage must be in (0, 1], got {coverage}")
    cells = free_cells(maze_map)
    dist = grid_distances(cells[0], maze_map)
    ordered = sorted(cells, key=lambda c: (dist[c], c))
    n = max(2, int(coverage * len(cells) + 1e-9))
    return ordered[:n]


class MazeEnv(TaskEnv):
    """Episodic PointMaze on the medium layout with the paper's protocol."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(self, coverage: float = 1.0, render_mode: str | None = None):
        super().__init__(HORIZON, DESCRIPTION, render_mode)
        self.maze_env = PointMazeEnv(
            maze_map=MEDIUM_MAZE, render_mode=render_mode, continuing_task=True, reset_target=False
        )
        self.coverage = coverage
        self.cells = coverage_cells(coverage)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(6,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.metadata = {"render_modes": ["rgb_array"], "render_fps": round(1 / self.maze_env.point_env.dt)}
        self._last_obs = np.zeros(6)

    @property
    def maze(self):
        return self.maze_env.maze

    @property
    def goal(self) -> np.ndarray:
        return self.maze_env.goal

    def _obs(self, point_obs: np.ndarray) -> np.ndarray:
        return np.concatenate([point_obs, self.maze_env.goal])

    def _reset_sim(self, options: dict[str, Any] | None) -> np.ndarray:
        seeded = self._np_random_seed_pending
        self._np_random_seed_pending = None
        options = options or {}
        goal_cell = options.get("goal_cell")
        reset_cell = options.get("reset_cell")
        if goal_cell is None:
            goal_cell = self.cells[self.np_random.integers(len(self.cells))]
        if reset_cell is None:
            others = [c for c in self.cells if c != tuple(goal_cell)]
            reset_cell = others[self.np_random.integers(len(others))]
        obs_dict, _ = self.maze_env.reset(
            seed=seeded, options={"goal_cell": np.asarray(goal_cell), "reset_cell": np.asarray(reset_cell)}
        )
        self._last_obs = self._obs(obs_dict["observation"])
        return self._last_obs

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        # The inner PointMaze env is seeded from the same seed, for its in-cell jitter.
        self._np_random_seed_pending = seed
        return super().reset(seed=seed, options=options)

    def _step_sim(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool]:
        obs_dict, _, _, _, _ = self.maze_env.step(action)
        self._last_obs = self._obs(obs_dict["observation"])
        success = bool(np.linalg.norm(obs_dict["achieved_goal"] - self.maze_env.goal) <= SUCCESS_DISTANCE)
        return self._last_obs, float(success), success, success

    def render(self):
        return self.maze_env.render()

    def close(self) -> None:
        self.maze_env.close()

    def _sim_state(self) -> dict[str, Any]:
        data = self.maze_env.point_env.data
        return {
            "qpos": data.qpos.copy(),
            "qvel": data.qvel.copy(),
            "time": float(data.time),
            "goal": self.maze_env.goal.copy(),
            "reset_pos": self.maze_env.reset_pos.copy(),
            "maze_np_random": self.maze_env.np_random.bit_generator.state,
            "last_obs": self._last_obs.copy(),
        }

    def _set_sim_state(self, state: dict[str, Any]) -> None:
        self.maze_env.goal = np.asarray(state["goal"], dtype=np.float64)
        self.maze_env.reset_pos = np.asarray(state["reset_pos"], dtype=np.float64)
        self.maze_env.update_target_site_pos()
        self.maze_env.np_random.bit_generator.state = state["maze_np_random"]
        point = self.maze_env.point_env
        point.set_state(np.asarray(state["qpos"]), np.asarray(state["qvel"]))
        point.data.time = state["time"]
        self._last_obs = np.asarray(state["last_obs"], dtype=np.float64)


class MazeExpert:
    """Grid planner + PD waypoint controller.

    At reset, the planner walks the shortest cell path from the start cell to the goal cell;
    its waypoints are the centres of the cells after the start, then the goal itself. The
    controller outputs a = clip(10 (waypoint - pos) - vel, -1, 1) and moves to the next
    waypoint within 0.1 of the current one. Optional Gaussian action noise (the paper's data
    used std 0.5) is added before clipping; the noisy action is the one executed and recorded.
    """

    def __init__(self, action_noise: float = 0.5, kp: float = 10.0, kd: float = 1.0, seed: int | None = None):
        self.action_noise = action_noise
        self.kp = kp
        self.kd = kd
        self.rng = np.random.default_rng(seed)
        self.waypoints: list[np.ndarray] = []

    def reset(self, env: TaskEnv, obs: np.ndarray) -> None:
        env = env.unwrapped
        assert isinstance(env, MazeEnv), "MazeExpert drives a MazeEnv"
        maze = env.maze
        start = tuple(int(v) for v in maze.cell_xy_to_rowcol(obs[:2]))
        goal_xy = np.asarray(obs[4:6], dtype=np.float64)
        goal = tuple(int(v) for v in maze.cell_xy_to_rowcol(goal_xy))
        dist = grid_distances(goal)
        free = set(dist)
        path = [start]
        while path[-1] != goal:
            path.append(min(_neighbours(path[-1], free), key=lambda c: (dist[c], c)))
        self.waypoints = [maze.cell_rowcol_to_xy(np.asarray(c)) for c in path[1:-1]] + [goal_xy]

    def act(self, obs: np.ndarray) -> np.ndarray:
        pos, vel = obs[:2].astype(np.float64), obs[2:4].astype(np.float64)
        while len(self.waypoints) > 1 and np.linalg.norm(self.waypoints[0] - pos) < 0.1:
            self.waypoints.pop(0)
        action = self.kp * (self.waypoints[0] - pos) - self.kd * vel
        if self.action_noise > 0:
            action = action + self.rng.normal(0.0, self.action_noise, size=2)
        return np.clip(action, -1.0, 1.0).astype(np.float32)


MAZE = register_task(
    TaskSpec(
        name="maze",
        env_type="drail_maze",
        gym_id="lerobot_drail/Maze-v0",
        description=DESCRIPTION,
        obs_names=("x", "y", "vx", "vy", "goal_x", "goal_y"),
        action_names=("force_x", "force_y"),
        horizon=HORIZON,
        fps=100,
        robot_type="point_mass",
        make_env=MazeEnv,
        make_expert=MazeExpert,
        success_metric=True,
        record_options={"coverage": 0.5},
        train_options={"coverage": 1.0},
        default_episodes=100,
        dataset_card="maze.md",
    )
)
