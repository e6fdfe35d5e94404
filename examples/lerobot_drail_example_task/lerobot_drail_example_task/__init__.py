"""A task for lerobot_drail from another package: a point in the unit square reaching a goal.

Observation (4): the point (x, y) and the goal (goal_x, goal_y). Action (2): a velocity in
[-1, 1]^2, moving the point by `speed` times it per step (clipped to the square). Success: the
point within `radius` of the goal, which ends the episode; horizon 30. Options (task options of
every command, `--env_options='{radius: 0.05}'`): `radius` and `speed`. The scripted expert
heads straight for the goal with a little Gaussian noise.

The package's pyproject.toml names `REACH` in the entry-point group `lerobot_drail.tasks`; once
installed, `lerobot-drail-convert --task=example_reach` and every other command find it.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from lerobot_drail.tasks.base import TaskEnv
from lerobot_drail.tasks.registry import TaskSpec

DESCRIPTION = "Move the point to the goal"
HORIZON = 30


class ReachEnv(TaskEnv):
    """The point and its goal, both drawn uniformly in the unit square at reset."""

    metadata = {"render_modes": [], "render_fps": 10}

    def __init__(self, radius: float = 0.1, speed: float = 0.1, render_mode: str | None = None):
        super().__init__(HORIZON, DESCRIPTION, render_mode)
        if radius <= 0 or speed <= 0:
            raise ValueError(f"example_reach: radius and speed must be positive, got {radius}, {speed}")
        self.radius, self.speed = float(radius), float(speed)
        self.observation_space = gym.spaces.Box(0.0, 1.0, shape=(4,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._point = np.zeros(2)
        self._goal = np.zeros(2)

    def _obs(self) -> np.ndarray:
        return np.concatenate([self._point, self._goal])

    def _reset_sim(self, options: dict[str, Any] | None) -> np.ndarray:
        self._point = self.np_random.uniform(0.0, 1.0, size=2)
        self._goal = self.np_random.uniform(0.0, 1.0, size=2)
        return self._obs()

    def _step_sim(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool]:
        self._point = np.clip(self._point + self.speed * action, 0.0, 1.0)
        distance = float(np.linalg.norm(self._point - self._goal))
        success = distance < self.radius
        return self._obs(), -distance, success, success

    # Exact resume of training runs: the env's whole state.
    def _sim_state(self) -> dict[str, Any]:
        return {"point": self._point.tolist(), "goal": self._goal.tolist()}

    def _set_sim_state(self, state: dict[str, Any]) -> None:
        self._point = np.asarray(state["point"], dtype=np.float64)
        self._goal = np.asarray(state["goal"], dtype=np.float64)


class ReachExpert:
    """Full speed towards the goal, plus N(0, noise^2) on each action component."""

    def __init__(self, seed: int = 0, noise: float = 0.1):
        self.rng = np.random.default_rng(seed)
        self.noise = noise

    def reset(self, env: TaskEnv, obs: np.ndarray) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        direction = obs[2:4] - obs[0:2]
        action = direction / max(float(np.linalg.norm(direction)), 1e-6)
        action = action + self.rng.normal(0.0, self.noise, size=2)
        return np.clip(action, -1.0, 1.0).astype(np.float32)


REACH = TaskSpec(
    name="example_reach",
    env_type="drail_example_reach",  # lerobot-eval --env.type=drail_example_reach
    gym_id="lerobot_drail_example_task/Reach-v0",
    description=DESCRIPTION,
    obs_names=("x", "y", "goal_x", "goal_y"),
    action_names=("vx", "vy"),
    horizon=HORIZON,
    fps=10,
    robot_type="point_2d",
    make_env=ReachEnv,
    make_expert=ReachExpert,
    success_metric=True,  # judged by info["is_success"], which TaskEnv sets from _step_sim
    train_options={"radius": 0.1, "speed": 0.1},
    record_options={"radius": 0.1, "speed": 0.1},
    default_episodes=50,
)
