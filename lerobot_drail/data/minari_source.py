"""Convert a local Minari dataset into a LeRobotDataset of one of our tasks.

`lerobot-drail-convert --task=<task> --source=minari:<dataset id or local path>`. The source is a
dataset in the local Minari store (`$MINARI_DATASETS_PATH`, default `~/.minari/datasets`), named
by its id (`D4RL/pointmaze/medium-v2`), or a dataset folder (the one holding `data/`, or `data/`
itself); nothing is downloaded. Needs the optional extra `lerobot_policy_drail[minari]`.

Observations are flattened into `observation.state` by the rule of the gym: tasks
(`lerobot_drail.tasks.gym_task`): a Box as it is; a Dict of Boxes as its non-goal keys in the
space's order, then `desired_goal` appended. `achieved_goal` is dropped: it repeats part of the
state (PointMaze's ball position). A `gym:<env id>` task therefore takes the Minari datasets of
its env as they are. For `D4RL/pointmaze/medium-v2` that is
`observation` (x, y, vx, vy) + `desired_goal` (goal x, goal y), exactly our Maze task's 6-dim
layout (both are gymnasium-robotics' PointMaze on the medium map). The names in the features
are the task's; the card gives the source layout. A dataset whose flattened observation or
action dim differs from the task's is refused.

Per frame: the observation before the action, the action, `next.reward`, `next.done` (the
episode's last frame), `next.truncated` (Minari's truncations), `next.success` (the step's info
`success` or `is_success`; false everywhere without one, and the card says so) and
`next.observation.state`, the observation after the action (the last frame's is the episode's
final observation, which Minari stores and a frame-per-action dataset would otherwise lose).
The fps is the env spec's `render_fps` (its gymnasium metadata), the task's without one.
Everything is read and validated before anything is written.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from lerobot.datasets.dataset_metadata import CODEBASE_VERSION

from lerobot_drail.data.cards import fill_card, task_card_values
from lerobot_drail.data.writer import Episode, write_episodes_dataset
from lerobot_drail.io.package_files import cards_dir
from lerobot_drail.tasks.gym_task import SUCCESS_INFO_KEYS, flatten_observations
from lerobot_drail.tasks.gym_task import observation_layout as gym_observation_layout

if TYPE_CHECKING:
    from lerobot_drail.tasks.registry import TaskSpec

PREFIX = "minari:"
CARD_TEMPLATE = "minari.md"


class MinariSourceError(ValueError):
    """A Minari dataset is missing, unreadable, empty or does not fit the task."""


@dataclass
class MinariDemonstrations:
    """The validated content of a Minari dataset, mapped onto a task's layout."""

    dataset_id: str
    data_path: Path
    minari_version: str  # the version that wrote the dataset
    env_spec: Any  # gymnasium EnvSpec or None
    layout: list[tuple[str, int]]  # (source key, dim) in the order flattened into observation.state
    fps: int
    fps_source: str
    success_key: str | None  # the info key read for next.success, None without one
    episodes: list[Episode]
    algorithm_name: str | None

    @property
    def n_frames(self) -> int:
        return sum(len(ep) for ep in self.episodes)


def _import_minari() -> Any:
    try:
        import minari
    except ImportError as e:
        raise MinariSourceError(
            f"--source=minari:... needs the minari package ({e.name or e} is missing): "
            "pip install 'lerobot_policy_drail[minari]'"
        ) from None
    return minari


def open_minari(ref: str) -> Any:
    """The MinariDataset named by `ref`: an existing folder, else a dataset id in the local store."""
    minari = _import_minari()
    ref = ref.removeprefix(PREFIX)
    if not ref:
        raise MinariSourceError(
            "--source=minari: needs a dataset id or a local dataset folder after 'minari:'"
        )
    path = Path(ref).expanduser()
    if path.exists():
        data = path / "data" if (path / "data").is_dir() else path
        if not (data / "metadata.json").is_file():
            raise MinariSourceError(
                f"{path} is not a Minari dataset (no metadata.json in it or in its data/)"
            )
        opener = lambda: minari.MinariDataset(data)  # noqa: E731
    else:
        opener = lambda: minari.load_dataset(ref, download=False)  # noqa: E731
    try:
        return opener()
    except FileNotFoundError:
        raise FileNotFoundError(
            f"Minari dataset {ref!r} is neither a folder nor in the local Minari store "
            f"({_store_dir(minari)}); nothing is downloaded"
        ) from None
    except (ImportError, OSError, ValueError, KeyError) as e:
        raise MinariSourceError(
            f"cannot read Minari dataset {ref!r}: {' '.join(str(e).split())[:200]}"
        ) from None


def _store_dir(minari: Any) -> str:
    try:
        from minari.storage.datasets_root_dir import get_dataset_path

        return str(Path(get_dataset_path("x")).parent)
    except Exception:  # noqa: BLE001  (only for the message)
        return "$MINARI_DATASETS_PATH or ~/.minari/datasets"


def observation_layout(space: Any, name: str) -> list[tuple[str, int]]:
    """The (key, dim) blocks flattened into `observation.state`: the gym: tasks' rule
    (`lerobot_drail.tasks.gym_task.observation_layout`), refusals as `MinariSourceError`."""
    try:
        return gym_observation_layout(space, name)
    except ValueError as e:
        raise MinariSourceError(str(e)) from None


def env_fps(env_spec: Any) -> int | None:
    """The env's `render_fps` (its class's gymnasium metadata), None if the spec does not give one."""
    if env_spec is None or not getattr(env_spec, "entry_point", None):
        return None
    try:
        from gymnasium.envs.registration import load_env_creator

        creator = (
            load_env_creator(env_spec.entry_point)
            if isinstance(env_spec.entry_point, str)
            else env_spec.entry_point
        )
        fps = getattr(creator, "metadata", {}).get("render_fps")
    except Exception:  # noqa: BLE001  (an env package that is not installed: fall back)
        return None
    return int(round(fps)) if fps else None


def read_minari(ref: str, task: TaskSpec) -> MinariDemonstrations:
    """Open, validate and map a Minari dataset onto `task`; raises `MinariSourceError` (or
    `FileNotFoundError`) with a one-line message naming the problem."""
    if task.is_image:
        raise MinariSourceError(
            f"task {task.name} has image observations; Minari conversion is for vector tasks"
        )
    dataset = open_minari(ref)
    name = dataset.spec.dataset_id
    layout = observation_layout(dataset.observation_space, name)
    obs_dim = sum(dim for _, dim in layout)
    action_shape = tuple(getattr(dataset.action_space, "shape", None) or ())
    action_dim = int(np.prod(action_shape)) if len(action_shape) == 1 else None
    if obs_dim != task.obs_dim or action_dim != task.action_dim:
        described = " + ".join(f"{key} {dim}" for key, dim in layout)
        raise MinariSourceError(
            f"Minari dataset {name} does not fit task {task.name}: its observations flatten to {obs_dim} "
            f"({described}) and its actions have shape {action_shape}; {task.name} takes {task.obs_dim} "
            f"({', '.join(task.obs_names)}) and ({task.action_dim},)"
        )
    if dataset.total_episodes == 0 or dataset.total_steps == 0:
        raise MinariSourceError(f"Minari dataset {name} holds no episodes")
    fps = env_fps(dataset.spec.env_spec)
    fps_source = "the env spec's render_fps" if fps else f"the {task.name} task's (the env spec gives none)"
    episodes, success_keys = [], set()
    for data in dataset.iterate_episodes():
        episode, key = _episode(name, data, layout)
        episodes.append(episode)
        success_keys.add(key)
    if len(success_keys) > 1:
        raise MinariSourceError(
            f"Minari dataset {name}: episodes disagree on their success info ({success_keys})"
        )
    metadata = dataset.storage.metadata
    return MinariDemonstrations(
        dataset_id=name,
        data_path=Path(dataset.spec.data_path),
        minari_version=str(dataset.spec.minari_version),
        env_spec=dataset.spec.env_spec,
        layout=layout,
        fps=fps or task.fps,
        fps_source=fps_source,
        success_key=success_keys.pop(),
        episodes=episodes,
        algorithm_name=metadata.get("algorithm_name"),
    )


def _episode(name: str, data: Any, layout: list[tuple[str, int]]) -> tuple[Episode, str | None]:
    """One Minari episode as an `Episode` (with next observations and truncations)."""
    n = len(data)
    where = f"Minari dataset {name}, episode {data.id}"
    if n == 0:
        raise MinariSourceError(f"{where} has no steps")
    obs = flatten_observations(data.observations, layout)
    if len(obs) != n + 1:
        raise MinariSourceError(f"{where}: {len(obs)} observations for {n} steps (expected {n + 1})")
    actions = np.asarray(data.actions, dtype=np.float32).reshape(n, -1)
    rewards = np.asarray(data.rewards, dtype=np.float32).reshape(n)
    for what, values in (("observations", obs), ("actions", actions), ("rewards", rewards)):
        if not np.isfinite(values).all():
            raise MinariSourceError(f"{where}: its {what} have NaN/Inf values")
    key = next((k for k in SUCCESS_INFO_KEYS if k in (data.infos or {})), None)
    success = np.zeros(n, dtype=bool)
    if key is not None:
        flags = np.asarray(data.infos[key]).reshape(-1).astype(bool)
        # Minari stores the reset's info first (n + 1 values): step t's info is flags[t + 1].
        if len(flags) not in (n, n + 1):
            raise MinariSourceError(f"{where}: info {key!r} has {len(flags)} values for {n} steps")
        success = flags[-n:]
    episode = Episode(
        obs=obs[:-1],
        actions=actions,
        rewards=rewards,
        success=success,
        next_obs=obs[1:],
        truncated=np.asarray(data.truncations, dtype=bool).reshape(n),
    )
    return episode, key


def convert_minari(
    ref: str, task: TaskSpec, root: Path, repo_id: str, overwrite: bool = False
) -> MinariDemonstrations:
    """Convert a Minari dataset into a LeRobotDataset at `root` (our writer, with next observations
    and truncations; card `datasets_cards/minari.md`). Nothing is written before it validates."""
    demos = read_minari(ref, task)
    template_path = cards_dir() / CARD_TEMPLATE
    if not template_path.is_file():
        raise FileNotFoundError(f"dataset card template {template_path} is missing")
    written = dataclasses.replace(task, fps=demos.fps)
    lengths = [len(ep) for ep in demos.episodes]
    n_success = sum(bool(ep.success.any()) for ep in demos.episodes)
    spec = demos.env_spec
    values = {
        **task_card_values(written, repo_id),
        "dataset_id": demos.dataset_id,
        "source_path": str(demos.data_path),
        "dataset_minari_version": demos.minari_version,
        "minari_version": _installed("minari"),
        "env_id": getattr(spec, "id", None) or "none recorded",
        "env_spec": json.dumps(_spec_dict(spec), default=str),
        "algorithm_name": demos.algorithm_name or "not recorded",
        "layout": " + ".join(f"`{key}` ({dim})" for key, dim in demos.layout),
        "fps_source": demos.fps_source,
        "task_fps": task.fps,
        "success_source": (
            f"the step info `{demos.success_key}` ({n_success} of {len(lengths)} episodes reach it)"
            if demos.success_key
            else "the dataset has no `success` / `is_success` info, so `next.success` is false on every frame "
            "(load with `trim_at_success=False`)"
        ),
        "n_episodes": len(lengths),
        "n_frames": demos.n_frames,
        "n_truncated": int(sum(bool(ep.truncated[-1]) for ep in demos.episodes)),
        "mean_episode_length": f"{np.mean(lengths):.1f}",
        "min_episode_length": min(lengths),
        "max_episode_length": max(lengths),
        "command": f"lerobot-drail-convert --task={task.name} --source={PREFIX}{demos.dataset_id} --repo_id={repo_id}",
        "lerobot_version": version("lerobot"),
        "codebase_version": CODEBASE_VERSION,
        "date": datetime.now(UTC).date().isoformat(),
    }
    card = fill_card(template_path.read_text(), values, written)
    write_episodes_dataset(
        written, root, repo_id, demos.episodes, card, overwrite=overwrite, transitions=True
    )
    return demos


def _spec_dict(spec: Any) -> dict[str, Any]:
    if spec is None:
        return {}
    fields = ("id", "entry_point", "max_episode_steps", "kwargs")
    return {name: getattr(spec, name, None) for name in fields}


def _installed(package: str) -> str:
    try:
        return version(package)
    except PackageNotFoundError:
        return "not installed"
