"""The task registry: one `TaskSpec` per task of the paper, looked up by name, and the generic
`gym:<env id>` tasks built on demand (`lerobot_drail.tasks.gym_task`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from lerobot_drail.tasks.base import BatchedEnv, TaskEnv


class Expert(Protocol):
    """A demonstrator: `reset` at the start of each episode, then `act` every step.

    An expert may also define `ends_episode() -> bool`, true when the action `act` last returned
    is the episode's last: recording then ends the episode after that step (which is recorded),
    before the env would (e.g. Maze's settling at the goal).
    """

    def reset(self, env: TaskEnv, obs: np.ndarray) -> None: ...

    def act(self, obs: np.ndarray) -> np.ndarray: ...


class UnknownTaskError(ValueError):
    pass


@dataclass(frozen=True)
class TaskSpec:
    """Everything the rest of the package needs to know about one task.

    `make_env(render_mode=None, **options)` builds one env; `options` are task levels such as
    the Maze expert coverage. `record_options` are the defaults used when recording expert
    demonstrations, `train_options` those of training and evaluation; `build_env` and
    `make_batched_env` merge them with a caller's options (`env_options`).
    """

    name: str
    env_type: str  # LeRobot EnvConfig type (`--env.type=`)
    gym_id: str  # id registered in gymnasium for LeRobot's evaluator
    description: str  # natural-language task string stored in datasets
    obs_names: tuple[str, ...]
    action_names: tuple[str, ...]
    horizon: int
    fps: int
    robot_type: str
    make_env: Callable[..., TaskEnv]
    make_expert: Callable[..., Expert] | None = None
    success_metric: bool = True  # False: the task is judged by its return only
    record_options: dict[str, Any] = field(default_factory=dict)
    train_options: dict[str, Any] = field(default_factory=dict)
    default_episodes: int = 100
    # A default transition budget instead of an episode count (the last episode is cut at it).
    default_transitions: int | None = None
    # Return-judged tasks (e.g. Walker): demonstrations keep only full-horizon episodes whose
    # return exceeds this.
    demo_min_return: float | None = None
    # Demonstrations are kept only when low < length < high (Maze: 75 < length < 600).
    demo_length_bounds: tuple[int, int] | None = None
    # Whether the adversarial learners cut each demonstration after its first success
    # (None: when the task has a success metric). Maze's demonstrations are used whole.
    trim_demos_at_success: bool | None = None
    dataset_card: str | None = None  # file name in datasets_cards/
    # Pixel tasks: observations are uint8 arrays of this (channels, height, width) shape and
    # `obs_names` names the channels (e.g. the stacked frames); None for vector observations.
    image_shape: tuple[int, int, int] | None = None
    # A faster drop-in for `BatchedEnv` over this task's envs (same results, bit for bit), used by
    # the trainer; None: the generic `BatchedEnv`.
    batched_env: Callable[..., BatchedEnv] | None = None
    # `make_env` takes any keyword (the gym: tasks pass them to gymnasium's `make`, which checks
    # them), so `check_options` accepts every name.
    open_options: bool = False
    # Whether `lerobot_envs` registers a gym id and a LeRobot `EnvConfig` (`--env.type=<env_type>`)
    # for the task; the gym: tasks have none.
    lerobot_env: bool = True

    @property
    def is_image(self) -> bool:
        return self.image_shape is not None

    @property
    def trims_demos_at_success(self) -> bool:
        return self.success_metric if self.trim_demos_at_success is None else self.trim_demos_at_success

    @property
    def obs_dim(self) -> int:
        return len(self.obs_names)

    @property
    def action_dim(self) -> int:
        return len(self.action_names)

    def check_options(self, options: dict[str, Any]) -> None:
        """Raise ValueError for option names the task does not have (levels such as `noise`)."""
        if self.open_options:
            return
        known = set(self.train_options) | set(self.record_options)
        unknown = sorted(set(options) - known)
        if unknown:
            raise ValueError(
                f"unknown option(s) {', '.join(unknown)} for task {self.name}; "
                f"known: {', '.join(sorted(known)) or '(none)'}"
            )

    def env_options(self, options: dict[str, Any] | None = None, record: bool = False) -> dict[str, Any]:
        """The options an env is built with: `record_options` when recording demonstrations
        (`record`), else `train_options` (training and evaluation), overridden by `options`."""
        return {**(self.record_options if record else self.train_options), **(options or {})}

    def build_env(
        self, options: dict[str, Any] | None = None, record: bool = False, render_mode: str | None = None
    ) -> TaskEnv:
        """One env with `env_options(options, record)`."""
        extra = {} if render_mode is None else {"render_mode": render_mode}
        return self.make_env(**extra, **self.env_options(options, record))

    def make_batched_env(self, num_envs: int, threads: int = 1, **options: Any) -> BatchedEnv:
        """`num_envs` training envs (`build_env(options)`) stepped together, on `threads` threads."""
        envs = [self.build_env(options) for _ in range(num_envs)]
        return (self.batched_env or BatchedEnv)(envs, threads=threads)


_TASKS: dict[str, TaskSpec] = {}


def register_task(spec: TaskSpec) -> TaskSpec:
    if spec.name in _TASKS:
        raise ValueError(f"task {spec.name!r} is already registered")
    _TASKS[spec.name] = spec
    return spec


GYM_PREFIX = "gym:"
# Task families built on demand from a name with this prefix and the task options
# (`gym:<env id>`, registered by `lerobot_drail.tasks.gym_task`).
_FAMILIES: dict[str, Callable[[str, dict[str, Any] | None], TaskSpec]] = {}


def register_task_family(prefix: str, build: Callable[[str, dict[str, Any] | None], TaskSpec]) -> None:
    """Tasks named `<prefix>...` are `build(name, options)`."""
    if prefix in _FAMILIES:
        raise ValueError(f"task family {prefix!r} is already registered")
    _FAMILIES[prefix] = build


def is_family_task(name: str) -> bool:
    """Whether `name` belongs to a task family (built on demand) rather than the registry."""
    return any(name.startswith(prefix) for prefix in _FAMILIES)


def get_task(name: str, options: dict[str, Any] | None = None) -> TaskSpec:
    """The task `name`: a registered task, or one of a family (`gym:<env id>`) built with the
    task options `options` (which shape such a spec; a registered task's does not depend on them)."""
    for prefix, build in _FAMILIES.items():
        if name.startswith(prefix):
            return build(name, options)
    try:
        return _TASKS[name]
    except KeyError:
        raise UnknownTaskError(
            f"unknown task {name!r}; known tasks: {', '.join(sorted(_TASKS))}, "
            f"or {GYM_PREFIX}<env id> for a registered gymnasium env"
        ) from None


def task_names() -> list[str]:
    return sorted(_TASKS)
