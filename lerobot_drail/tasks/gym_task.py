"""Generic tasks: `gym:<env id>` is any registered gymnasium env with a Box action space and a Box,
or Dict of Boxes, observation space (`--task=gym:InvertedPendulum-v5`, `task: gym:PointMaze_UMaze-v3`).

Observations are flattened into one float32 vector by `observation_layout`, the package's one
rule (Minari conversion uses it too): a Box as it is (any shape, flattened in C order); a Dict
of Boxes as its non-goal keys in the space's order (gymnasium sorts Dict keys), then
`desired_goal`; `achieved_goal` is dropped (it repeats part of the state). PointMaze's
`achieved_goal`, `desired_goal`, `observation` become `observation` (4) + `desired_goal` (2).
Actions are the Box flattened; the env clips them to its bounds.

Task options (`--env_options` / `env_options:` in configs, `--options` of lerobot-drail-eval):

* `max_episode_steps`: gymnasium's time limit (in env steps; default the env spec's; an env
  without one needs it);
* `frame_skip`: each action is repeated this many env steps, the rewards summed (default 1);
  the horizon is then ceil(max_episode_steps / frame_skip) actions;
* `success_key`: the step-info key read as the success flag: `auto` (default) takes `success`
  or `is_success`, whichever a probe (a reset with seed 0, then one step with the action-space
  midpoint) reports; `none` judges the task by its return (`success_metric=False`), as does
  `auto` when the probe reports neither; any other value is the key to read;
* any other name is a keyword of the env's constructor, passed to `gymnasium.make`.

There is no scripted expert: such a task learns from a converted dataset (`lerobot-drail-convert
--task=gym:<id> --source=minari:<dataset>`) or from its own reward (PPO,
`configs/gym/expert_ppo.yaml`). The user's guide is docs/your-own-task.md.
Training resumes exactly by replay: an env's state is its episode's reset seed and the actions
taken since, which gymnasium's seeded envs reproduce.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from lerobot_drail.tasks.base import TaskEnv
from lerobot_drail.tasks.registry import GYM_PREFIX, TaskSpec, UnknownTaskError, register_task_family

GOAL_KEY = "desired_goal"
DROPPED_KEYS = ("achieved_goal",)
# Info keys read as a step's success flag, in this order.
SUCCESS_INFO_KEYS = ("success", "is_success")
SUCCESS_AUTO = "auto"
SUCCESS_NONE = "none"
# The dataset fps of an env whose metadata gives no `render_fps`.
DEFAULT_FPS = 30
_SEED_BOUND = 2**31


def observation_layout(space: gym.Space, name: str) -> list[tuple[str, int]]:
    """The (key, dim) blocks flattened into one observation vector, in order (see the module
    doc); a Box is the one block `observation`. Raises ValueError naming `name` otherwise."""
    if isinstance(space, gym.spaces.Box):
        return [("observation", int(np.prod(space.shape)))]
    if isinstance(space, gym.spaces.Dict):
        blocks = []
        for key, sub in space.spaces.items():
            if not isinstance(sub, gym.spaces.Box):
                raise ValueError(
                    f"{name}: observation key {key!r} is a {type(sub).__name__}; only Box (or a Dict of Boxes) "
                    "observations can be flattened into observation.state"
                )
            if key not in DROPPED_KEYS and key != GOAL_KEY:
                blocks.append((key, int(np.prod(sub.shape))))
        if GOAL_KEY in space.spaces:
            blocks.append((GOAL_KEY, int(np.prod(space.spaces[GOAL_KEY].shape))))
        return blocks
    raise ValueError(
        f"{name}: {type(space).__name__} observations are not supported (only Box, or a Dict of Boxes)"
    )


def flatten_observations(observations: Any, layout: list[tuple[str, int]]) -> np.ndarray:
    """A batch of observations (leading axis: time or env) as float32 rows in `layout`'s order."""
    if not isinstance(observations, dict):
        obs = np.asarray(observations)
        return obs.reshape(len(obs), -1).astype(np.float32)
    return np.concatenate(
        [np.asarray(observations[key]).reshape(len(observations[key]), -1) for key, _ in layout], axis=1
    ).astype(np.float32)


def flatten_observation(observation: Any, layout: list[tuple[str, int]]) -> np.ndarray:
    """One observation as a float64 vector in `layout`'s order."""
    if not isinstance(observation, dict):
        return np.asarray(observation, dtype=np.float64).reshape(-1)
    return np.concatenate([np.asarray(observation[key], dtype=np.float64).reshape(-1) for key, _ in layout])


def _flat_bounds(space: gym.Space, layout: list[tuple[str, int]]) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(space, gym.spaces.Box):
        return space.low.reshape(-1), space.high.reshape(-1)
    subs = [space.spaces[key] for key, _ in layout]
    return (
        np.concatenate([s.low.reshape(-1) for s in subs]),
        np.concatenate([s.high.reshape(-1) for s in subs]),
    )


def _checked_layout(
    name: str, observation_space: gym.Space, action_space: gym.Space
) -> list[tuple[str, int]]:
    """The observation layout of an env whose spaces a gym: task takes; ValueError otherwise."""
    if not isinstance(action_space, gym.spaces.Box):
        raise ValueError(
            f"{name}: its action space is a {type(action_space).__name__}; gym: tasks need a Box action space"
        )
    space = observation_space
    if isinstance(space, gym.spaces.Box) and space.dtype == np.uint8 and len(space.shape) == 3:
        raise ValueError(f"{name}: image observations {space.shape} are not supported by gym: tasks")
    return observation_layout(space, name)


def env_spec(env_id: str) -> gym.envs.registration.EnvSpec:
    """The registered spec of `env_id` (a `module:Env-v0` id imports its module first)."""
    try:
        return gym.spec(env_id)
    except (gym.error.Error, ImportError) as e:
        raise UnknownTaskError(
            f"unknown task {GYM_PREFIX}{env_id}: {' '.join(str(e).split())} (a gym: task needs a registered "
            "gymnasium env id)"
        ) from None


class GymTaskEnv(TaskEnv):
    """A registered gymnasium env as a task env: flat observations (`observation_layout`), a flat
    Box action, the time limit as its horizon, an optional frame skip and success from the info."""

    def __init__(
        self,
        env_id: str,
        render_mode: str | None = None,
        max_episode_steps: int | None = None,
        frame_skip: int = 1,
        success_key: str | None = SUCCESS_AUTO,
        **env_kwargs: Any,
    ):
        spec = env_spec(env_id)
        name = f"{GYM_PREFIX}{env_id}"
        if isinstance(frame_skip, bool) or not isinstance(frame_skip, int) or frame_skip < 1:
            raise ValueError(f"{name}: frame_skip must be a positive integer, got {frame_skip!r}")
        limit = max_episode_steps if max_episode_steps is not None else spec.max_episode_steps
        if limit is None:
            raise ValueError(
                f"{name} has no time limit in its gymnasium spec; pass the option max_episode_steps"
            )
        if isinstance(limit, bool) or not isinstance(limit, int) or limit < 1:
            raise ValueError(f"{name}: max_episode_steps must be a positive integer, got {limit!r}")
        if render_mode is not None:
            env_kwargs["render_mode"] = render_mode
        try:
            self.env = gym.make(env_id, max_episode_steps=limit, disable_env_checker=True, **env_kwargs)
        except TypeError as e:  # an unknown or mistyped constructor keyword
            raise ValueError(f"{name}: cannot make the env with options {env_kwargs}: {e}") from None
        super().__init__(math.ceil(limit / frame_skip), f"{env_id} (gymnasium)", render_mode)
        self.env_id = env_id
        self.frame_skip = frame_skip
        self.max_episode_steps = limit
        inner_obs, inner_act = self.env.observation_space, self.env.action_space
        try:
            self.layout = _checked_layout(name, inner_obs, inner_act)
        except ValueError:
            self.env.close()
            raise
        low, high = _flat_bounds(inner_obs, self.layout)
        self.observation_space = gym.spaces.Box(
            low.astype(np.float32), high.astype(np.float32), shape=low.shape, dtype=np.float32
        )
        self._action_shape, self._action_dtype = inner_act.shape, inner_act.dtype
        self.action_space = gym.spaces.Box(
            inner_act.low.reshape(-1).astype(np.float32),
            inner_act.high.reshape(-1).astype(np.float32),
            dtype=np.float32,
        )
        render_fps = self.env.metadata.get("render_fps")
        self.fps = max(1, round(render_fps / frame_skip)) if render_fps else DEFAULT_FPS
        self.metadata = {**self.metadata, "render_fps": self.fps}
        self._seed_pending: int | None = None
        self._episode_seed: int | None = None
        self._reset_options: dict[str, Any] | None = None
        self._actions: list[list[float]] = []
        self._inner_truncated = False
        if success_key == SUCCESS_AUTO:
            success_key = self._probe_success_key()
        self.success_key = None if success_key in (None, SUCCESS_NONE) else str(success_key)

    def _probe_success_key(self) -> str | None:
        """The first of `SUCCESS_INFO_KEYS` in the info of one step (after a reset with seed 0)
        with the action-space midpoint, or of the reset; None when neither reports one."""
        _, reset_info = self.env.reset(seed=0)
        low, high = self.env.action_space.low, self.env.action_space.high
        action = np.where(np.isfinite(low) & np.isfinite(high), (low + high) / 2, 0.0)
        _, _, _, _, info = self.env.step(action.astype(self._action_dtype))
        return next((k for k in SUCCESS_INFO_KEYS if k in info or k in reset_info), None)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self._seed_pending = seed
        return super().reset(seed=seed, options=options)

    def _reset_sim(self, options: dict[str, Any] | None) -> np.ndarray:
        seed, self._seed_pending = self._seed_pending, None
        # Every episode starts from an explicit seed (drawn from this env's generator when the
        # reset gives none), so that its state is the seed and the actions since.
        self._episode_seed = int(self.np_random.integers(_SEED_BOUND)) if seed is None else int(seed)
        self._reset_options = options
        self._actions = []
        self._inner_truncated = False
        obs, _ = self.env.reset(seed=self._episode_seed, options=options)
        return flatten_observation(obs, self.layout)

    def _advance(self, action: np.ndarray) -> tuple[Any, float, bool, bool, bool]:
        """`frame_skip` env steps of `action` (fewer when the episode ends): (obs, summed reward,
        success on any of them, terminated, truncated by the env)."""
        inner_action = action.reshape(self._action_shape).astype(self._action_dtype)
        total, success = 0.0, False
        for _ in range(self.frame_skip):
            obs, reward, terminated, truncated, info = self.env.step(inner_action)
            total += float(reward)
            success = success or (self.success_key is not None and bool(info.get(self.success_key, False)))
            if terminated or truncated:
                break
        return obs, total, success, bool(terminated), bool(truncated)

    def _step_sim(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool]:
        self._actions.append([float(a) for a in action])
        obs, reward, success, terminated, truncated = self._advance(action)
        self._inner_truncated = truncated and not terminated
        return flatten_observation(obs, self.layout), reward, success, terminated

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        # The env's own truncations (its time limit falls on the last action of the horizon).
        return obs, reward, terminated, truncated or self._inner_truncated, info

    def render(self):
        return self.env.render()

    def close(self) -> None:
        self.env.close()

    # --- exact resume by replay --------------------------------------------------------------
    def _sim_state(self) -> dict[str, Any]:
        if self._episode_seed is None:
            raise RuntimeError("reset the env before saving its state")
        return {
            "episode_seed": self._episode_seed,
            "reset_options": self._reset_options,
            "actions": [list(a) for a in self._actions],
        }

    def _set_sim_state(self, state: dict[str, Any]) -> None:
        self._episode_seed = int(state["episode_seed"])
        self._reset_options = state.get("reset_options")
        self._actions = [list(a) for a in state["actions"]]
        self._inner_truncated = False
        self.env.reset(seed=self._episode_seed, options=self._reset_options)
        for action in self._actions:
            self._advance(np.asarray(action, dtype=np.float64))


@dataclass(frozen=True)
class GymEnvFactory:
    """`TaskSpec.make_env` of a gym task: a `GymTaskEnv` with the success key its spec resolved."""

    env_id: str
    success_key: str

    def __call__(self, render_mode: str | None = None, **options: Any) -> GymTaskEnv:
        return GymTaskEnv(
            self.env_id, render_mode=render_mode, **{**options, "success_key": self.success_key}
        )


_SPECS: dict[tuple[str, str], TaskSpec] = {}


def build_gym_task(name: str, options: dict[str, Any] | None = None) -> TaskSpec:
    """The `TaskSpec` of `gym:<env id>` with the task options `options` (which can change its
    horizon, layout and success), built from one probe env and cached per (name, options)."""
    env_id = name.removeprefix(GYM_PREFIX)
    if not env_id:
        raise UnknownTaskError(f"task {name!r} names no env: use gym:<gymnasium env id>")
    options = dict(options or {})
    key = (name, json.dumps(options, sort_keys=True, default=repr))
    if key in _SPECS:
        return _SPECS[key]
    probe = GymTaskEnv(env_id, **options)
    try:
        names = [f"{block}_{i}" for block, dim in probe.layout for i in range(dim)]
        spec = TaskSpec(
            name=name,
            env_type="gym",
            gym_id=env_id,
            description=probe.task_description,
            obs_names=tuple(names),
            action_names=tuple(f"action_{i}" for i in range(probe.action_space.shape[0])),
            horizon=probe.horizon,
            fps=probe.fps,
            robot_type="gymnasium",
            make_env=GymEnvFactory(env_id, probe.success_key or SUCCESS_NONE),
            success_metric=probe.success_key is not None,
            # Demonstrations are the user's: used whole, as converted.
            trim_demos_at_success=False,
            open_options=True,
            lerobot_env=False,
        )
    finally:
        probe.close()
    _SPECS[key] = spec
    return spec


register_task_family(GYM_PREFIX, build_gym_task)
