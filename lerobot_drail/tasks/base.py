"""Task environments: a gymnasium env with a horizon, success flag and task text (flat float32
vector or uint8 image observations), and a synchronous batched runner over several of them."""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np


class TaskEnv(gym.Env):
    """Base of every task env.

    Observations are arrays of the observation space's shape and dtype: flat float32 vectors,
    or uint8 images for pixel tasks; `info["is_success"]` is set on every step; the
    episode is truncated after `horizon` steps; actions are clipped to the action space.
    `task` / `task_description` are attributes because LeRobot's evaluator reads them.
    Subclasses implement `_reset_sim`, `_step_sim` and, for exact resumption, `_sim_state` /
    `_set_sim_state`.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, horizon: int, task_description: str, render_mode: str | None = None):
        super().__init__()
        self.horizon = horizon
        self._max_episode_steps = horizon
        self.task = task_description
        self.task_description = task_description
        self.render_mode = render_mode
        self.elapsed_steps = 0

    # --- to implement -------------------------------------------------------------------
    def _reset_sim(self, options: dict[str, Any] | None) -> np.ndarray:
        raise NotImplementedError

    def _step_sim(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool]:
        """Returns (obs, env_reward, success, terminated)."""
        raise NotImplementedError

    def _sim_state(self) -> dict[str, Any]:
        raise NotImplementedError(f"{type(self).__name__} cannot save its state")

    def _set_sim_state(self, state: dict[str, Any]) -> None:
        raise NotImplementedError(f"{type(self).__name__} cannot restore its state")

    # --- gymnasium API ------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.elapsed_steps = 0
        obs = self._reset_sim(options)
        return obs.astype(self.observation_space.dtype), {"is_success": False}

    def step(self, action):
        action = np.clip(np.asarray(action, dtype=np.float64), self.action_space.low, self.action_space.high)
        obs, reward, success, terminated = self._step_sim(action)
        self.elapsed_steps += 1
        truncated = (not terminated) and self.elapsed_steps >= self.horizon
        return (
            obs.astype(self.observation_space.dtype),
            float(reward),
            bool(terminated),
            bool(truncated),
            {"is_success": bool(success)},
        )

    def get_state(self) -> dict[str, Any]:
        """Everything needed to continue this env exactly (JSON-serialisable)."""
        return {
            "elapsed_steps": self.elapsed_steps,
            "np_random": _jsonable(self.np_random.bit_generator.state),
            "sim": {k: _jsonable(v) for k, v in self._sim_state().items()},
        }

    def set_state(self, state: dict[str, Any]) -> None:
        self.elapsed_steps = int(state["elapsed_steps"])
        self.np_random.bit_generator.state = state["np_random"]
        self._set_sim_state(state["sim"])


def get_mujoco_state(model: Any, data: Any) -> np.ndarray:
    """MuJoCo's full integration state (time, qpos, qvel, act, warm start, controls, applied
    forces, mocap poses, ...): what continuing a simulation bit-for-bit needs."""
    import mujoco

    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state, spec)
    return state


def set_mujoco_state(model: Any, data: Any, state: Any) -> None:
    """Restore a `get_mujoco_state` vector and recompute the derived quantities (mj_forward)."""
    import mujoco

    mujoco.mj_setState(model, data, np.asarray(state, dtype=np.float64), mujoco.mjtState.mjSTATE_INTEGRATION)
    mujoco.mj_forward(model, data)


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    return value


@dataclass
class BatchStep:
    """One step of a `BatchedEnv`; rows are envs."""

    obs: np.ndarray  # next observations (after autoreset for finished envs)
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    success: np.ndarray
    final_obs: np.ndarray  # last observation of each finished episode (rows of unfinished envs = obs)


class BatchedEnv:
    """Steps N task envs in one process; a finished env is reset in the same step.

    A thin, allocation-light replacement for gymnasium's SyncVectorEnv (no per-step info
    dictionaries), with `get_state`/`set_state` so training can resume mid-episode. With
    `threads` > 1 the envs are stepped in that many contiguous groups in parallel (the same
    results; it pays where the simulator releases the GIL, as MuJoCo does).
    Observations are stacked as `[num_envs, *obs_shape]` in the observation space's dtype.
    """

    def __init__(self, envs: list[TaskEnv], threads: int = 1):
        if not envs:
            raise ValueError("BatchedEnv needs at least one env")
        if threads < 1:
            raise ValueError(f"threads must be positive, got {threads}")
        self.envs = envs
        self.num_envs = len(envs)
        self.single_observation_space = envs[0].observation_space
        self.single_action_space = envs[0].action_space
        space = self.single_observation_space
        self._obs = np.zeros((self.num_envs, *space.shape), dtype=space.dtype)
        # Contiguous groups of envs; the calling thread steps the first, a pool the others.
        self.threads = min(threads, self.num_envs)
        bounds = np.linspace(0, self.num_envs, self.threads + 1).round().astype(int).tolist()
        self._groups = [range(lo, hi) for lo, hi in zip(bounds[:-1], bounds[1:], strict=True)]
        self._pool = ThreadPoolExecutor(self.threads - 1) if self.threads > 1 else None

    def _each_env(self, advance: Callable[[int], None]) -> None:
        """`advance(i)` for every env `i`, in order, or with `threads` > 1 one group of envs per
        thread. MuJoCo releases the GIL while it steps, so the groups' simulations run in
        parallel; `advance` must touch only env `i`'s simulation and rows, so the results do
        not depend on the number of threads."""
        if self._pool is None:
            for i in range(self.num_envs):
                advance(i)
            return
        futures = [self._pool.submit(_advance_group, advance, group) for group in self._groups[1:]]
        _advance_group(advance, self._groups[0])
        for future in futures:
            future.result()

    def reset(self, seed: int | None = None) -> np.ndarray:
        for i, env in enumerate(self.envs):
            self._obs[i], _ = env.reset(seed=None if seed is None else seed + i)
        return self._obs.copy()

    def step(self, actions: np.ndarray) -> BatchStep:
        n = self.num_envs
        reward = np.zeros(n, dtype=np.float32)
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        success = np.zeros(n, dtype=bool)
        final_obs = np.empty_like(self._obs)

        def advance(i: int) -> None:
            env = self.envs[i]
            obs, reward[i], terminated[i], truncated[i], info = env.step(actions[i])
            success[i] = info["is_success"]
            final_obs[i] = obs
            if terminated[i] or truncated[i]:
                obs, _ = env.reset()
            self._obs[i] = obs

        self._each_env(advance)
        return BatchStep(self._obs.copy(), reward, terminated, truncated, success, final_obs)

    def _end_episodes(self, obs: np.ndarray, terminated: np.ndarray) -> np.ndarray:
        """For runners that step the simulations themselves: count the step in every env, reset
        the finished ones into their rows of `obs` (as `TaskEnv.step` then `reset` would) and keep
        `obs` as the current observations. Returns the truncated flags."""
        truncated = np.zeros(self.num_envs, dtype=bool)
        for i, env in enumerate(self.envs):
            env = env.unwrapped
            env.elapsed_steps += 1
            truncated[i] = not terminated[i] and env.elapsed_steps >= env.horizon
            if terminated[i] or truncated[i]:
                obs[i], _ = env.reset()
        self._obs[:] = obs
        return truncated

    def get_state(self) -> dict[str, Any]:
        return {"obs": self._obs.tolist(), "envs": [env.get_state() for env in self.envs]}

    def set_state(self, state: dict[str, Any]) -> np.ndarray:
        if len(state["envs"]) != self.num_envs:
            raise ValueError(f"saved state has {len(state['envs'])} envs, this runner has {self.num_envs}")
        for env, env_state in zip(self.envs, state["envs"], strict=True):
            env.set_state(env_state)
        self._obs[:] = np.asarray(state["obs"], dtype=self._obs.dtype)
        return self._obs.copy()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
        for env in self.envs:
            env.close()


def _advance_group(advance: Callable[[int], None], group: range) -> None:
    for i in group:
        advance(i)
