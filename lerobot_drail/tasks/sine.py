"""Sine: the paper's one-dimensional toy for visualising learned rewards.

Observation (1): a state s drawn uniformly from [0, 10] at reset and again after every step,
independently of the action (each step is a fresh context). Action (1): a in [-1.5, 1.5].
Horizon 100, no success and no termination. The expert acts
a = sin(2 pi 0.1 s) + N(0, 0.05^2); its demonstrations only cover the ten disjoint intervals
[0, 0.5], [1, 1.5], ..., [9, 9.5], so the expert data is a discontinuous sine wave.

The intervals come from the env, not the expert: with `expert_intervals=True` (the option the
expert dataset is recorded with) the state sampler draws s uniformly from the union of the ten
intervals; training and evaluation use the whole of [0, 10] (`expert_intervals=False`).

The environment reward, -(a - sin(2 pi 0.1 s))^2, is a diagnostic for reports only (the
adversarial learners never see it); in the gaps between the intervals it measures how well a
policy extrapolates the sine, which the demonstrations do not show.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from lerobot_drail.tasks.base import TaskEnv
from lerobot_drail.tasks.registry import TaskSpec, register_task

DESCRIPTION = "Sine: output a = sin(2 pi 0.1 s) for the state s"
HORIZON = 100
STATE_RANGE = (0.0, 10.0)
ACTION_LIMIT = 1.5
FREQUENCY = 0.1  # a = sin(2 pi FREQUENCY s)
EXPERT_NOISE = 0.05
# The expert's support: [k, k + 0.5] for k = 0 .. 9.
INTERVALS: tuple[tuple[float, float], ...] = tuple((float(k), k + 0.5) for k in range(10))


def target_action(s: np.ndarray | float) -> np.ndarray:
    """The noise-free expert action sin(2 pi 0.1 s)."""
    return np.sin(2.0 * np.pi * FREQUENCY * np.asarray(s, dtype=np.float64))


def in_expert_intervals(s: np.ndarray | float) -> np.ndarray:
    """Whether each state lies in one of the ten expert intervals."""
    s = np.asarray(s, dtype=np.float64)
    return (s >= INTERVALS[0][0]) & (s <= INTERVALS[-1][1]) & (np.mod(s, 1.0) <= 0.5)


class SineEnv(TaskEnv):
    """The Sine toy: i.i.d. states, 1-D action, horizon 100, no success."""

    metadata = {"render_modes": [], "render_fps": 10}

    def __init__(self, expert_intervals: bool = False, render_mode: str | None = None):
        super().__init__(HORIZON, DESCRIPTION, render_mode)
        self.expert_intervals = bool(expert_intervals)
        self.observation_space = gym.spaces.Box(*STATE_RANGE, shape=(1,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-ACTION_LIMIT, ACTION_LIMIT, shape=(1,), dtype=np.float32)
        self._state = np.zeros(1)

    def sample_state(self) -> np.ndarray:
        """One state from the env's sampler (its own seeded RNG)."""
        if self.expert_intervals:
            low, high = INTERVALS[self.np_random.integers(len(INTERVALS))]
        else:
            low, high = STATE_RANGE
        return np.array([self.np_random.uniform(low, high)])

    def _reset_sim(self, options: dict[str, Any] | None) -> np.ndarray:
        self._state = self.sample_state()
        return self._state

    def _step_sim(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool]:
        reward = -float((action[0] - target_action(self._state[0])) ** 2)
        self._state = self.sample_state()  # the next state ignores the action
        return self._state, reward, False, False

    def _sim_state(self) -> dict[str, Any]:
        return {"state": self._state.copy()}

    def _set_sim_state(self, state: dict[str, Any]) -> None:
        self._state = np.asarray(state["state"], dtype=np.float64)


class SineExpert:
    """a = sin(2 pi 0.1 s) + N(0, action_noise^2), clipped to the action space."""

    def __init__(self, action_noise: float = EXPERT_NOISE, seed: int | None = None):
        self.action_noise = action_noise
        self.rng = np.random.default_rng(seed)

    def reset(self, env: TaskEnv, obs: np.ndarray) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        action = target_action(obs[:1])
        if self.action_noise > 0:
            action = action + self.rng.normal(0.0, self.action_noise, size=1)
        return np.clip(action, -ACTION_LIMIT, ACTION_LIMIT).astype(np.float32)


SINE = register_task(
    TaskSpec(
        name="sine",
        env_type="drail_sine",
        gym_id="lerobot_drail/Sine-v0",
        description=DESCRIPTION,
        obs_names=("s",),
        action_names=("a",),
        horizon=HORIZON,
        fps=10,
        robot_type="toy_1d",
        make_env=SineEnv,
        make_expert=SineExpert,
        success_metric=False,
        record_options={"expert_intervals": True},
        train_options={"expert_intervals": False},
        default_episodes=20,  # 20 x 100 steps = the paper's 2000 expert pairs
        dataset_card="sine.md",
    )
)
