"""LeRobot glue for every registered task: a gymnasium id and an `EnvConfig` type.

For each `TaskSpec`, importing this module registers

* the gym id `task.gym_id`, whose env is `task.make_env(render_mode, **task.train_options)` wrapped
  so observations are `{"agent_pos": float32 (obs_dim,)}` (the key LeRobot maps to
  `observation.state`), or for pixel tasks `{"pixels": uint8 (H, W, C)}` (channel-last, which
  LeRobot's `preprocess_observation` turns into `observation.image`, float (C, H, W) in [0, 1]), and
* a LeRobot `EnvConfig` subclass registered as `task.env_type`, so that
  `lerobot-eval --env.type=<env_type>` (and `lerobot-train --env.type=...`) work.

LeRobot 0.7 builds envs from `EnvConfig.sim_settings()` through its `gym` simulator integration
(`gym.make(gym_id, **gym_kwargs)`, vector envs without autoreset). The config passes
`canonical=True`, so the env returns what that integration maps onto LeRobot's keys and what
`lerobot-eval` needs for its videos: `agent_pos` (-> `observation.state`), or for pixel tasks
`observation.image` as float (C, H, W) in [0, 1] (the values 0.6's `preprocess_observation` made
from the uint8 frames), plus `pixels: {"render": uint8 (H, W, 3)}` (-> `observation.images.render`,
the frame LeRobot's `render()` returns; our policies do not read it).

Both are generated from the task registry; a new task only needs its `TaskSpec`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, make_dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_IMAGE, OBS_STATE

from lerobot_drail.tasks.base import TaskEnv
from lerobot_drail.tasks.registry import TaskSpec, get_task, task_names

STATE_KEY = "agent_pos"
PIXELS_KEY = "pixels"
RENDER_NAME = "render"  # `pixels: {"render": frame}` -> `observation.images.render`
# Passed by lerobot-eval in `reset(options=...)`; it is not a task option.
_LEROBOT_RESET_KEYS = ("lerobot_new_rollout",)


class AgentPosObservation(gym.ObservationWrapper):
    """Wraps a `TaskEnv` so its flat observation becomes `{"agent_pos": obs}`.

    `task`, `task_description`, `horizon` and `_max_episode_steps` are plain attributes of the
    wrapper because LeRobot's vector-env evaluator reads them through `env.call(...)`.
    """

    def __init__(self, env: TaskEnv):
        super().__init__(env)
        inner = env.observation_space
        self.observation_space = gym.spaces.Dict(
            {STATE_KEY: gym.spaces.Box(inner.low, inner.high, shape=inner.shape, dtype=np.float32)}
        )
        self.task = env.task
        self.task_description = env.task_description
        self.horizon = env.horizon
        self._max_episode_steps = env._max_episode_steps

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if options:
            options = {k: v for k, v in options.items() if k not in _LEROBOT_RESET_KEYS} or None
        return super().reset(seed=seed, options=options)

    def observation(self, observation: np.ndarray) -> dict[str, np.ndarray]:
        return {STATE_KEY: np.asarray(observation, dtype=np.float32)}


class PixelsObservation(AgentPosObservation):
    """Wraps a pixel `TaskEnv` (uint8 (C, H, W) observations) so its observation becomes
    `{"pixels": uint8 (H, W, C)}`, the channel-last layout LeRobot's evaluator expects."""

    def __init__(self, env: TaskEnv):
        gym.ObservationWrapper.__init__(self, env)
        c, h, w = env.observation_space.shape
        self.observation_space = gym.spaces.Dict(
            {PIXELS_KEY: gym.spaces.Box(0, 255, shape=(h, w, c), dtype=np.uint8)}
        )
        self.task = env.task
        self.task_description = env.task_description
        self.horizon = env.horizon
        self._max_episode_steps = env._max_episode_steps

    def observation(self, observation: np.ndarray) -> dict[str, np.ndarray]:
        return {PIXELS_KEY: np.ascontiguousarray(np.moveaxis(observation, 0, -1))}


class CanonicalObservation(AgentPosObservation):
    """Wraps a `TaskEnv` for LeRobot 0.7's `gym` simulator integration: `{"agent_pos": obs}` (or
    `{"observation.image": float32 (C, H, W) in [0, 1]}` for pixel tasks) plus the rendered RGB
    frame as `{"pixels": {"render": uint8 (H, W, 3)}}`, from which `lerobot-eval` takes its videos.
    """

    def __init__(self, env: TaskEnv):
        gym.ObservationWrapper.__init__(self, env)
        self.task = env.task
        self.task_description = env.task_description
        self.horizon = env.horizon
        self._max_episode_steps = env._max_episode_steps
        self.is_image = len(env.observation_space.shape) == 3
        inner = env.observation_space
        obs_space = (
            {OBS_IMAGE: gym.spaces.Box(0.0, 1.0, shape=inner.shape, dtype=np.float32)}
            if self.is_image
            else {STATE_KEY: gym.spaces.Box(inner.low, inner.high, shape=inner.shape, dtype=np.float32)}
        )
        frame_shape = self._probe_frame_shape()
        self.observation_space = gym.spaces.Dict(
            {
                **obs_space,
                PIXELS_KEY: gym.spaces.Dict(
                    {RENDER_NAME: gym.spaces.Box(0, 255, shape=frame_shape, dtype=np.uint8)}
                ),
            }
        )

    def _probe_frame_shape(self) -> tuple[int, int, int]:
        """The render size, from one frame (after a seeded reset: some envs render only then)."""
        if self.env.render_mode != "rgb_array":
            raise ValueError(
                "LeRobot's simulator envs need render_mode='rgb_array' (for lerobot-eval's videos)"
            )
        self.env.reset(seed=0)
        return tuple(np.asarray(self.env.render()).shape)

    def observation(self, observation: np.ndarray) -> dict[str, Any]:
        frame = np.ascontiguousarray(np.asarray(self.env.render(), dtype=np.uint8))
        if self.is_image:
            obs: dict[str, Any] = {OBS_IMAGE: np.asarray(observation, dtype=np.float32) / np.float32(255)}
        else:
            obs = {STATE_KEY: np.asarray(observation, dtype=np.float32)}
        return {**obs, PIXELS_KEY: {RENDER_NAME: frame}}


def make_lerobot_env(
    task_name: str, render_mode: str | None = "rgb_array", canonical: bool = False, **options: Any
) -> gym.Env:
    """Gym entry point: the task env with `train_options` (overridden by `options`), dict obs
    (`canonical`: LeRobot 0.7's simulator form, see `CanonicalObservation`)."""
    task = get_task(task_name)
    env = task.build_env(options, render_mode=render_mode)
    if canonical:
        return CanonicalObservation(env)
    return PixelsObservation(env) if task.is_image else AgentPosObservation(env)


@dataclass
class DrailEnvConfig(EnvConfig):
    """Base of the generated env configs; `task_name` is set per subclass.

    `options` override the task's `train_options` (e.g. `--env.options='{coverage: 0.5}'`).
    """

    task_name: ClassVar[str] = ""
    render_mode: str = "rgb_array"
    options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.task not in (None, self.task_name):
            raise ValueError(
                f"env type {self.type!r} is the task {self.task_name!r}; got --env.task={self.task!r}"
            )
        self.task = self.task_name

    @property
    def spec(self) -> TaskSpec:
        return get_task(self.task_name)

    @property
    def package_name(self) -> str:
        return "lerobot_drail"

    @property
    def gym_id(self) -> str:
        return self.spec.gym_id

    @property
    def gym_kwargs(self) -> dict[str, Any]:
        return {"render_mode": self.render_mode, **self.spec.env_options(self.options)}

    def sim_settings(self) -> dict[str, Any]:
        """LeRobot 0.7's description of the simulator: the `gym` integration on our gym id, with
        observations in its canonical form, the task's names, fps, robot and instruction."""
        spec = self.spec
        return {
            "type": "gym",
            "task": self.task,
            "fps": self.fps,
            "control_mode": "delta",
            "state_names": () if spec.is_image else tuple(spec.obs_names),
            "action_names": tuple(spec.action_names),
            "robot_type": spec.robot_type,
            "kwargs": {
                "gym_id": self.gym_id,
                "gym_kwargs": {**self.gym_kwargs, "canonical": True},
                "disable_env_checker": self.disable_env_checker,
                "instruction": spec.description,
            },
        }


def env_features(task: TaskSpec) -> dict[str, PolicyFeature]:
    """Raw env features of a task, in LeRobot's `EnvConfig.features` format (images HWC)."""
    action = PolicyFeature(type=FeatureType.ACTION, shape=(task.action_dim,))
    if task.is_image:
        c, h, w = task.image_shape
        return {ACTION: action, PIXELS_KEY: PolicyFeature(type=FeatureType.VISUAL, shape=(h, w, c))}
    return {ACTION: action, STATE_KEY: PolicyFeature(type=FeatureType.STATE, shape=(task.obs_dim,))}


def env_features_map(task: TaskSpec) -> dict[str, str]:
    """Raw env keys -> LeRobot policy keys (`EnvConfig.features_map`)."""
    return (
        {ACTION: ACTION, PIXELS_KEY: OBS_IMAGE} if task.is_image else {ACTION: ACTION, STATE_KEY: OBS_STATE}
    )


def _class_name(task: TaskSpec) -> str:
    return "".join(p.capitalize() for p in re.split(r"[^0-9a-zA-Z]+", task.name) if p) + "EnvConfig"


def make_env_config_class(task: TaskSpec) -> type[DrailEnvConfig]:
    """Build (not register) the `EnvConfig` dataclass of one task."""
    fields = [
        ("task", str | None, field(default=task.name)),
        ("fps", int, field(default=task.fps)),
        ("features", dict[str, PolicyFeature], field(default_factory=lambda: env_features(task))),
        (
            "features_map",
            dict[str, str],
            field(default_factory=lambda: env_features_map(task)),
        ),
    ]
    cls = make_dataclass(
        _class_name(task),
        fields,
        bases=(DrailEnvConfig,),
        namespace={"task_name": task.name, "__doc__": f"LeRobot env config of the {task.name!r} task."},
    )
    cls.__module__ = __name__
    return cls


ENV_CONFIGS: dict[str, type[DrailEnvConfig]] = {}


def register_lerobot_envs() -> None:
    """Register the gym id and `EnvConfig` of every task not registered yet (idempotent)."""
    for name in task_names():
        task = get_task(name)
        if task.gym_id not in gym.registry:
            gym.register(
                task.gym_id,
                entry_point=f"{__name__}:make_lerobot_env",
                kwargs={"task_name": task.name, "render_mode": "rgb_array"},
                max_episode_steps=task.horizon,
                disable_env_checker=True,
            )
        if task.env_type not in EnvConfig.get_known_choices():
            cls = make_env_config_class(task)
            EnvConfig.register_subclass(task.env_type)(cls)
            ENV_CONFIGS[task.name] = cls
            globals()[cls.__name__] = cls


register_lerobot_envs()
