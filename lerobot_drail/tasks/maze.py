"""Maze: gymnasium-robotics PointMaze on the medium layout (D4RL maze2d-medium), episodic.

Observation (6): x, y, vx, vy, goal x, goal y. Action (2): force on x and y in [-1, 1].
Horizon 400; success when the ball is within 0.5 of the goal, which ends the episode.

The start and goal distributions are those of the paper's original D4RL-based env:
- the 26 locations (the 25 free cells in (row, col) order, then the D4RL goal tile (6, 6))
  are shuffled twice by `numpy.random.RandomState(123)`; at coverage c the first
  `int(26 c)` locations of the first shuffle are the allowed start cells, those of the second
  the allowed goal cells (two scattered subsets; start and goal are drawn independently, so they
  may share a cell);
- a location's point is 0.2 off the cell centre towards +row, +col (where the original's ball
  sits at qpos = (row, col)); the ball starts at the point + U(-0.1, 0.1) per axis with
  velocity N(0, 0.1^2) per axis, and the goal is its point + U(-0.1, 0.1) per axis.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections import deque
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium_robotics.envs.maze.maps import MEDIUM_MAZE
from gymnasium_robotics.envs.maze.point_maze import PointMazeEnv

from lerobot_drail.tasks.base import BatchedEnv, BatchStep, TaskEnv, get_mujoco_state, set_mujoco_state
from lerobot_drail.tasks.registry import TaskSpec, register_task

DESCRIPTION = "Maze (PointMaze medium): move the ball to the goal"
SUCCESS_DISTANCE = 0.5
HORIZON = 400
COVERAGES = (0.25, 0.5, 0.75, 1.0)
# The original's D4RL goal tile, appended after the sorted free cells.
D4RL_GOAL_CELL = (6, 6)
SUBSET_SEED = 123
# Offset of a location's point from its cell centre, in (row, col) cells.
LOCATION_OFFSET = 0.2
RESET_POSITION_NOISE = 0.1  # uniform half-width, per axis
RESET_VELOCITY_STD = 0.1
GOAL_NOISE = 0.1  # uniform half-width, per axis
# Expert recording (the original's demonstration script).
DEMO_MAX_STEPS = 600
DEMO_LENGTH_BOUNDS = (75, 600)  # kept when 75 < length < 600
WAYPOINT_JITTER = 0.2  # intermediate waypoints: point - U(0, 1) * 0.2 per (row, col) axis
# Advance to the next waypoint (and end a demonstration) within this, once the ball moved less than
# this since the expert's previous step.
WAYPOINT_RADIUS = 0.1

Cell = tuple[int, int]


def free_cells(maze_map: list[list[int]] = MEDIUM_MAZE) -> list[Cell]:
    return [(i, j) for i, row in enumerate(maze_map) for j, v in enumerate(row) if v != 1]


def locations(maze_map: list[list[int]] = MEDIUM_MAZE) -> list[Cell]:
    """The original's 26 start/goal locations in its order: free cells sorted, the goal tile last."""
    cells = sorted(free_cells(maze_map))
    return [c for c in cells if c != D4RL_GOAL_CELL] + [D4RL_GOAL_CELL]


def _neighbours(cell: Cell, free: set[Cell]) -> list[Cell]:
    """The free 4-neighbours of `cell` in the original planner's action order: column - 1,
    column + 1, row - 1, row + 1 (its grid actions UP, DOWN, LEFT, RIGHT, whose (x, y) is (row, col))."""
    i, j = cell
    return [c for c in ((i, j - 1), (i, j + 1), (i - 1, j), (i + 1, j)) if c in free]


def grid_distances(target: Cell, maze_map: list[list[int]] = MEDIUM_MAZE) -> dict[Cell, int]:
    """Shortest 4-connected path length from every free cell to `target` (breadth-first search)."""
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


def shortest_path(start: Cell, goal: Cell, maze_map: list[list[int]] = MEDIUM_MAZE) -> list[Cell]:
    """The original planner's cell path from `start` to `goal`, both included.

    The original runs tabular Q-iteration on the grid (reward on the goal cell, deterministic
    moves) and follows the first action of highest value. Equally short moves have exactly equal
    values, so it takes a shortest path and, among equally short next cells, the first in its
    action order (`_neighbours`); this walks the breadth-first distances with the same order.
    """
    dist = grid_distances(goal, maze_map)
    free = set(dist)
    path = [start]
    while path[-1] != goal:
        nexts = _neighbours(path[-1], free)
        best = min(dist[c] for c in nexts)
        path.append(next(c for c in nexts if dist[c] == best))
    return path


def coverage_subsets(coverage: float) -> tuple[list[Cell], list[Cell]]:
    """(start cells, goal cells) allowed at an expert coverage level, in shuffle order.

    6/13/19/26 cells each at 25/50/75/100 %; lower coverages are prefixes of higher ones.
    """
    if not 0 < coverage <= 1:
        raise ValueError(f"coverage must be in (0, 1], got {coverage}")
    locs = np.asarray(locations())
    rng = np.random.RandomState(SUBSET_SEED)
    n = int(len(locs) * coverage)
    if n < 1:
        raise ValueError(f"coverage {coverage} allows no location (at least {1 / len(locs):.3f} needed)")
    starts = [tuple(int(v) for v in c) for c in rng.permutation(locs)[:n]]
    goals = [tuple(int(v) for v in c) for c in rng.permutation(locs)[:n]]
    return starts, goals


def remove_leaked_maze_xml(maze_env: PointMazeEnv) -> None:
    """Delete the maze model file that gymnasium-robotics 1.4.2 writes straight into the temp
    folder (`ant_maze<time>.xml`, one per env) and never removes. MuJoCo has read it by now.
    Later releases keep it in a folder of their own and clean it up on `close`; that one is left
    alone."""
    path = getattr(maze_env, "tmp_xml_file_path", None)
    if path and os.path.dirname(os.path.abspath(path)) == os.path.abspath(tempfile.gettempdir()):
        with contextlib.suppress(FileNotFoundError):
            os.remove(path)


class MazeEnv(TaskEnv):
    """Episodic PointMaze on the medium layout with the paper's protocol.

    `horizon` and `terminate_on_success` exist for recording demonstrations, which run up to
    600 steps and are ended by the expert rather than by the env's success flag.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(
        self,
        coverage: float = 1.0,
        horizon: int = HORIZON,
        terminate_on_success: bool = True,
        render_mode: str | None = None,
    ):
        super().__init__(horizon, DESCRIPTION, render_mode)
        self.maze_env = PointMazeEnv(
            maze_map=MEDIUM_MAZE, render_mode=render_mode, continuing_task=True, reset_target=False
        )
        remove_leaked_maze_xml(self.maze_env)
        self.coverage = coverage
        self.terminate_on_success = terminate_on_success
        self.start_cells, self.goal_cells = coverage_subsets(coverage)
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

    def location_point(self, cell: Cell) -> np.ndarray:
        """The xy point of a location: `LOCATION_OFFSET` off the cell centre towards +row, +col."""
        return cell_point(self.maze, cell)

    def cell_of(self, xy: np.ndarray) -> Cell:
        return tuple(int(v) for v in self.maze.cell_xy_to_rowcol(np.asarray(xy, dtype=np.float64)))

    def _obs(self) -> np.ndarray:
        data = self.maze_env.point_env.data
        return np.concatenate([data.qpos, data.qvel, self.maze_env.goal])

    def _reset_sim(self, options: dict[str, Any] | None) -> np.ndarray:
        options = options or {}
        rng = self.np_random
        reset_cell = options.get("reset_cell")
        goal_cell = options.get("goal_cell")
        if reset_cell is None:
            reset_cell = self.start_cells[rng.integers(len(self.start_cells))]
        qpos = self.location_point(tuple(reset_cell)) + rng.uniform(
            -RESET_POSITION_NOISE, RESET_POSITION_NOISE, 2
        )
        qvel = rng.normal(0.0, RESET_VELOCITY_STD, 2)
        if goal_cell is None:
            goal_cell = self.goal_cells[rng.integers(len(self.goal_cells))]
        goal = self.location_point(tuple(goal_cell)) + rng.uniform(-GOAL_NOISE, GOAL_NOISE, 2)

        point = self.maze_env.point_env
        point.reset()
        point.set_state(qpos, qvel)
        self.maze_env.goal = goal
        self.maze_env.reset_pos = qpos.copy()
        self.maze_env.update_target_site_pos()
        self._last_obs = self._obs()
        return self._last_obs

    def _step_sim(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool]:
        obs_dict, _, _, _, _ = self.maze_env.step(action)
        self._last_obs = self._obs()
        success = bool(np.linalg.norm(obs_dict["achieved_goal"] - self.maze_env.goal) <= SUCCESS_DISTANCE)
        return self._last_obs, float(success), success, success and self.terminate_on_success

    def render(self):
        return self.maze_env.render()

    def close(self) -> None:
        self.maze_env.close()

    def _sim_state(self) -> dict[str, Any]:
        point = self.maze_env.point_env
        return {
            "mujoco": get_mujoco_state(point.model, point.data),
            "goal": self.maze_env.goal.copy(),
            "reset_pos": self.maze_env.reset_pos.copy(),
            "last_obs": self._last_obs.copy(),
        }

    def _set_sim_state(self, state: dict[str, Any]) -> None:
        self.maze_env.goal = np.asarray(state["goal"], dtype=np.float64)
        self.maze_env.reset_pos = np.asarray(state["reset_pos"], dtype=np.float64)
        self.maze_env.update_target_site_pos()
        point = self.maze_env.point_env
        set_mujoco_state(point.model, point.data, state["mujoco"])
        self._last_obs = np.asarray(state["last_obs"], dtype=np.float64)


def cell_point(
    maze: Any, cell: Cell, offset: tuple[float, float] = (LOCATION_OFFSET, LOCATION_OFFSET)
) -> np.ndarray:
    """The xy of `cell`'s centre moved by `offset` (row, col) cells; +row is -y, +col is +x."""
    centre = maze.cell_rowcol_to_xy(np.asarray(cell))
    scale = maze.maze_size_scaling
    return centre + scale * np.array([offset[1], -offset[0]])


class MazeExpert:
    """The original's demonstrator: grid planner + PD waypoint controller.

    At reset the planner walks the shortest cell path from the start cell to the goal cell
    (`shortest_path`: among equally short paths, the original's action order). Each intermediate
    cell's waypoint is its location point minus U(0, 1) * 0.2 per (row, col) axis (fresh per
    waypoint); the last waypoint is the goal cell's point (not the jittered goal).

    Each `act` first decides on the observation it is given whether the demonstration is over:
    the ball is within 0.1 of the goal cell's point and moved less than 0.1 since the previous
    call (at the first call: since the start cell's point). It then outputs
    a = clip(10 (w - p) - v, -1, 1) towards the current waypoint w (the goal cell's point once
    over) and, if the ball is within 0.1 of w (and moved less than 0.1), moves on to the next
    waypoint for the following call: at most one waypoint per step, after the action. Gaussian
    action noise (std 0.5 in the paper's data) is added to that clipped action and the sum clipped
    again; the noisy action is executed and recorded. `ends_episode` is true once `act` has
    returned the action of the observation it judged over: that step is executed and recorded,
    and the demonstration ends after it (not at the env's success).
    """

    def __init__(self, action_noise: float = 0.5, kp: float = 10.0, kd: float = 1.0, seed: int | None = None):
        self.action_noise = action_noise
        self.kp = kp
        self.kd = kd
        self.rng = np.random.default_rng(seed)
        self.waypoints: list[np.ndarray] = []
        self.index = 0  # the current waypoint
        self._goal_point = np.zeros(2)
        self._prev_pos = np.zeros(2)
        self._over = False

    def reset(self, env: TaskEnv, obs: np.ndarray) -> None:
        env = env.unwrapped
        assert isinstance(env, MazeEnv), "MazeExpert drives a MazeEnv"
        start = env.cell_of(obs[:2])
        goal = env.cell_of(obs[4:6])
        path = shortest_path(start, goal)
        self.waypoints = [
            cell_point(env.maze, cell, tuple(LOCATION_OFFSET - WAYPOINT_JITTER * self.rng.uniform(0, 1, 2)))
            for cell in path[1:-1]
        ] + [env.location_point(goal)]
        self.index = 0
        self._goal_point = env.location_point(goal)
        self._prev_pos = env.location_point(start)
        self._over = False

    def act(self, obs: np.ndarray) -> np.ndarray:
        pos, vel = obs[:2].astype(np.float64), obs[2:4].astype(np.float64)
        still = np.linalg.norm(self._prev_pos - pos) < WAYPOINT_RADIUS
        self._over = bool(np.linalg.norm(pos - self._goal_point) < WAYPOINT_RADIUS and still)
        target = self._goal_point if self._over else self.waypoints[self.index]
        action = np.clip(self.kp * (target - pos) - self.kd * vel, -1.0, 1.0)
        if not self._over and still and np.linalg.norm(pos - target) < WAYPOINT_RADIUS:
            self.index = min(self.index + 1, len(self.waypoints) - 1)
        self._prev_pos = pos
        if self.action_noise > 0:
            action = action + self.rng.normal(0.0, self.action_noise, size=2)
        return np.clip(action, -1.0, 1.0).astype(np.float32)

    def ends_episode(self) -> bool:
        """Whether the action `act` last returned is the demonstration's last."""
        return self._over


class MazeBatchedEnv(BatchedEnv):
    """`BatchedEnv` over `MazeEnv`s that steps their MuJoCo data directly.

    Per env and step, gymnasium-robotics clips the velocity through `set_state` (a full
    `mj_forward`, which `mj_step` recomputes from the same state), steps, then runs
    `mj_rnePostConstraint`, whose outputs nothing reads. This runner clips the velocity in
    place, sets the control and calls `mj_step` alone, then computes observations, success and
    episode ends for the whole batch in numpy; resets, states and rendering stay the envs' own.
    Results are bit for bit those of `BatchedEnv` (tested over whole episodes).
    """

    def __init__(self, envs: list[TaskEnv], threads: int = 1):
        super().__init__(envs, threads)
        self.maze_envs: list[MazeEnv] = [env.unwrapped for env in envs]
        if not all(isinstance(env, MazeEnv) for env in self.maze_envs):
            raise TypeError("MazeBatchedEnv runs MazeEnvs only")
        self._models = [env.maze_env.point_env.model for env in self.maze_envs]
        self._datas = [env.maze_env.point_env.data for env in self.maze_envs]
        self._state = np.zeros((self.num_envs, 6))  # float64 qpos, qvel, goal per env

    def step(self, actions: np.ndarray) -> BatchStep:
        space = self.single_action_space
        actions = np.clip(np.asarray(actions, dtype=np.float64), space.low, space.high)
        state = self._state

        def advance(i: int) -> None:
            data = self._datas[i]
            np.clip(data.qvel, -5.0, 5.0, out=data.qvel)
            data.ctrl[:] = actions[i]
            mujoco.mj_step(self._models[i], data)
            state[i, :2] = data.qpos
            state[i, 2:4] = data.qvel
            state[i, 4:] = self.maze_envs[i].maze_env.goal

        self._each_env(advance)
        # The env's distance is `np.linalg.norm` of one vector, the square root of a BLAS dot
        # product; numpy's row-wise norm sums the squares in another order (last-bit differences).
        diff = state[:, :2] - state[:, 4:]
        success = np.sqrt([d.dot(d) for d in diff]) <= SUCCESS_DISTANCE
        obs = state.astype(self._obs.dtype)
        final_obs = obs.copy()
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        for i, env in enumerate(self.maze_envs):
            env._last_obs = state[i].copy()
            env.elapsed_steps += 1
            terminated[i] = success[i] and env.terminate_on_success
            truncated[i] = not terminated[i] and env.elapsed_steps >= env.horizon
            if terminated[i] or truncated[i]:
                obs[i], _ = env.reset()
        self._obs[:] = obs
        return BatchStep(obs.copy(), success.astype(np.float32), terminated, truncated, success, final_obs)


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
        record_options={"coverage": 0.5, "horizon": DEMO_MAX_STEPS, "terminate_on_success": False},
        train_options={"coverage": 1.0},
        default_episodes=100,
        demo_length_bounds=DEMO_LENGTH_BOUNDS,
        trim_demos_at_success=False,
        dataset_card="maze.md",
        batched_env=MazeBatchedEnv,
    )
)
