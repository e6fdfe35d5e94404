"""Record scripted-expert demonstrations straight into a LeRobotDataset v3 folder.

The dataset is written into a temporary sibling folder and renamed onto `root` only once it
is complete (parquet closed, metadata finalized, card written), so `root` is never half-written.
`write_episodes_dataset` is the same writer for episodes that come from elsewhere (a converted
demonstration file, `lerobot_drail.data.original`).
"""

from __future__ import annotations

import os
import shutil
import string
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from lerobot.datasets.dataset_metadata import CODEBASE_VERSION

import lerobot_drail

if TYPE_CHECKING:
    from lerobot_drail.tasks.registry import TaskSpec

NEXT_OBS_KEY = "next.observation.state"
OVERWRITE_FLAG = "--overwrite=true"


class ExpertFailedError(RuntimeError):
    """The scripted expert succeeds too rarely to collect the requested demonstrations."""


@dataclass
class RecordSummary:
    """What `record_expert_dataset` wrote."""

    root: Path
    repo_id: str
    n_episodes: int
    n_frames: int
    attempts: int
    expert_success_rate: float  # kept episodes / attempted episodes
    options: dict[str, Any]  # the env options used (task defaults merged with overrides)
    seed: int


@dataclass
class Episode:
    """One episode as written into a dataset (one frame per transition)."""

    obs: np.ndarray  # [T, obs_dim] float32 (pixel tasks: [T, C, H, W] uint8), observation before each action
    actions: np.ndarray  # [T, action_dim] float32, executed (clipped) action
    rewards: np.ndarray  # [T] float32
    success: np.ndarray  # [T] bool
    # Optional (converted datasets, `write_episodes_dataset(..., transitions=True)`): the
    # observation after each action, the last one the episode's final observation, and the
    # source's truncation flags.
    next_obs: np.ndarray | None = None  # [T, obs_dim] float32
    truncated: np.ndarray | None = None  # [T] bool

    def __len__(self) -> int:
        return len(self.actions)

    def head(self, n: int) -> Episode:
        """The first `n` transitions (an episode cut at a transition budget)."""
        cut = [None if v is None else v[:n] for v in (self.next_obs, self.truncated)]
        return Episode(self.obs[:n], self.actions[:n], self.rewards[:n], self.success[:n], *cut)


def dataset_features(task: TaskSpec, transitions: bool = False) -> dict[str, dict[str, Any]]:
    """The LeRobot feature schema of an expert dataset of `task` (pixel tasks store their
    observation as the image `observation.image`, see `lerobot_drail.data.images`); with
    `transitions` (vector tasks), also `next.observation.state` and `next.truncated`."""
    if task.is_image:
        from lerobot_drail.data.images import IMAGE_KEY, image_feature

        obs_feature = {IMAGE_KEY: image_feature(task)}
    else:
        obs_feature = {
            "observation.state": {"dtype": "float32", "shape": (task.obs_dim,), "names": list(task.obs_names)}
        }
    features = {
        **obs_feature,
        "action": {"dtype": "float32", "shape": (task.action_dim,), "names": list(task.action_names)},
        "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
        "next.done": {"dtype": "bool", "shape": (1,), "names": None},
        "next.success": {"dtype": "bool", "shape": (1,), "names": None},
    }
    if transitions:
        if task.is_image:
            raise ValueError(f"transitions are stored for vector tasks only, not for {task.name}")
        features[NEXT_OBS_KEY] = {**obs_feature["observation.state"]}
        features["next.truncated"] = {"dtype": "bool", "shape": (1,), "names": None}
    return features


def cards_dir() -> Path:
    """The repository's `datasets_cards/` folder (card templates)."""
    return Path(lerobot_drail.__file__).resolve().parents[1] / "datasets_cards"


def record_expert_dataset(
    task: TaskSpec,
    root: Path,
    repo_id: str,
    n_episodes: int | None = None,
    seed: int = 0,
    options: dict | None = None,
    expert_kwargs: dict | None = None,
    overwrite: bool = False,
    n_transitions: int | None = None,
) -> RecordSummary:
    """Roll out `task`'s scripted expert and keep its successful episodes as a LeRobotDataset.

    Attempt k resets the env with seed `seed + k`; attempts stop once `n_episodes` successes
    are kept (default `task.default_episodes`) and at most `2 * n_episodes` are made.
    With a transition budget instead (`n_transitions`, or `task.default_transitions` when
    neither count is given), episodes are kept until they hold `n_transitions` frames and the
    last one is cut at the budget; attempts stop with an error once more than half fail.
    Raises `FileExistsError` if `root` exists and `overwrite` is False; with `overwrite` the
    old dataset is replaced only after the new one is complete.
    """
    root = Path(root)
    if n_episodes is not None and n_transitions is not None:
        raise ValueError("give either n_episodes or n_transitions, not both")
    if n_episodes is None and n_transitions is None:
        n_transitions = task.default_transitions
    if n_transitions is not None:
        if isinstance(n_transitions, bool) or not isinstance(n_transitions, int) or n_transitions <= 0:
            raise ValueError(f"n_transitions must be a positive integer, got {n_transitions!r}")
        n_episodes = -(-n_transitions // task.horizon)  # at least this many episodes
    n_episodes = task.default_episodes if n_episodes is None else n_episodes
    if isinstance(n_episodes, bool) or not isinstance(n_episodes, int) or n_episodes <= 0:
        raise ValueError(f"n_episodes must be a positive integer, got {n_episodes!r}")
    if task.make_expert is None:
        raise ValueError(f"task {task.name!r} has no scripted expert to record demonstrations with")
    check_destination(root, overwrite)
    template = _card_template(task)

    env_options = task.env_options(options, record=True)
    env = task.make_env(**env_options)
    try:
        expert = task.make_expert(seed=seed, **(expert_kwargs or {}))
        card_values = _static_card_values(
            task, env, expert, repo_id, n_episodes, seed, env_options, expert_kwargs, n_transitions
        )
        _check_placeholders(template, set(card_values) | _DYNAMIC_CARD_KEYS, task)

        def write(tmp: Path) -> None:
            nonlocal kept, attempts
            kept, attempts = _record_into(tmp, task, env, expert, repo_id, n_episodes, seed, n_transitions)
            n_frames = sum(len(ep) for ep in kept)
            success_rate = len(kept) / attempts
            card = template.format_map(
                {
                    **card_values,
                    "n_episodes": len(kept),
                    "n_frames": n_frames,
                    "attempts": attempts,
                    "expert_success_rate": f"{success_rate:.3f}",
                    "expert_success_percent": f"{100 * success_rate:.1f}",
                    "mean_episode_length": f"{n_frames / len(kept):.1f}",
                    "episode_returns": ", ".join(f"{float(ep.rewards.sum()):.1f}" for ep in kept),
                    "date": datetime.now(UTC).date().isoformat(),
                }
            )
            (tmp / "README.md").write_text(card)

        kept: list[Episode] = []
        attempts = 0
        write_atomically(root, write)
    finally:
        env.close()

    n_frames = sum(len(ep) for ep in kept)
    success_rate = len(kept) / attempts
    return RecordSummary(
        root=root,
        repo_id=repo_id,
        n_episodes=len(kept),
        n_frames=n_frames,
        attempts=attempts,
        expert_success_rate=success_rate,
        options=env_options,
        seed=seed,
    )


def write_episodes_dataset(
    task: TaskSpec,
    root: Path,
    repo_id: str,
    episodes: Iterable[Episode],
    card: str,
    overwrite: bool = False,
    transitions: bool = False,
) -> None:
    """Writes `episodes` as a LeRobotDataset of `task` (the schema of `dataset_features`) with
    `card` as its README.md, atomically like `record_expert_dataset`. With `transitions`, every
    episode's `next_obs` and `truncated` are stored too."""
    root = Path(root)
    check_destination(root, overwrite)

    def write(tmp: Path) -> None:
        with _new_dataset(tmp, task, repo_id, transitions) as dataset:
            for episode in episodes:
                _add_episode(dataset, task, episode)
        (tmp / "README.md").write_text(card)

    write_atomically(root, write)


def write_atomically(root: Path, write: Callable[[Path], None]) -> None:
    """Runs `write(tmp)` on a temporary sibling of `root`, then renames it onto `root`; on any
    failure neither the temporary folder nor parents created for it are left behind."""
    created_parents = [p for p in reversed(root.parents) if not p.exists()]
    root.parent.mkdir(parents=True, exist_ok=True)
    tmp = root.parent / f".{root.name}.tmp-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        write(tmp)
        _replace(tmp, root)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        for parent in reversed(created_parents):
            if parent.is_dir() and not any(parent.iterdir()):
                parent.rmdir()
        raise


def check_destination(root: Path, overwrite: bool) -> None:
    if not root.exists():
        return
    if not overwrite:
        raise FileExistsError(f"{root} already exists; pass {OVERWRITE_FLAG} to replace it")
    # Refuse to replace anything that is not a dataset (a typo in --root must not delete a folder).
    if not root.is_dir() or not ((root / "meta" / "info.json").is_file() or not any(root.iterdir())):
        raise FileExistsError(f"{root} exists and is not a LeRobot dataset; refusing to overwrite it")


def _record_into(
    tmp: Path,
    task: TaskSpec,
    env: Any,
    expert: Any,
    repo_id: str,
    n_episodes: int,
    seed: int,
    n_transitions: int | None = None,
) -> tuple[list[Episode], int]:
    """Writes the dataset into `tmp`; returns the kept episodes and the number of attempts."""
    kept: list[Episode] = []
    max_attempts = 2 * n_episodes
    attempts = 0
    frames = 0

    def done() -> bool:
        return len(kept) >= n_episodes if n_transitions is None else frames >= n_transitions

    with _new_dataset(tmp, task, repo_id) as dataset:
        while not done():
            if n_transitions is not None and attempts - len(kept) > max(n_episodes, len(kept)):
                raise ExpertFailedError(
                    f"the {task.name} expert succeeded in only {len(kept)} of {attempts} episodes "
                    f"(fewer than half); cannot collect {n_transitions} transitions"
                )
            if n_transitions is None and len(kept) + (max_attempts - attempts) < n_episodes:
                raise ExpertFailedError(
                    f"the {task.name} expert succeeded in only {len(kept)} of {attempts} episodes "
                    f"(fewer than half); cannot collect {n_episodes} successful demonstrations "
                    f"within {max_attempts} attempts"
                )
            episode = rollout(task, env, expert, seed + attempts)
            attempts += 1
            if not keeps_episode(task, episode):
                continue
            if n_transitions is not None and frames + len(episode) > n_transitions:
                episode = episode.head(n_transitions - frames)
            frames += len(episode)
            kept.append(episode)
            # Only kept episodes reach the writer, so no episode buffer is ever discarded.
            _add_episode(dataset, task, episode)
    return kept, attempts


@contextmanager
def _new_dataset(tmp: Path, task: TaskSpec, repo_id: str, transitions: bool = False) -> Iterator[Any]:
    """A new LeRobotDataset at `tmp` for writing episodes, finalized on every exit.

    On failure the parquet writers are closed before the caller deletes the folder: otherwise
    a later garbage-collected finalize() would recreate files inside it.
    """
    dataset = _create_dataset(tmp, task, repo_id, transitions)
    try:
        with _quiet_datasets():
            yield dataset
    except BaseException:
        with suppress(Exception):
            dataset.finalize()
        raise
    dataset.finalize()
    if task.is_image:
        from lerobot_drail.data.images import remove_empty_image_dirs

        remove_empty_image_dirs(tmp)


def _create_dataset(tmp: Path, task: TaskSpec, repo_id: str, transitions: bool = False) -> Any:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset.create(
        repo_id,
        fps=int(task.fps),
        features=dataset_features(task, transitions),
        root=tmp,
        robot_type=task.robot_type,
        use_videos=False,
    )


def _add_episode(dataset: Any, task: TaskSpec, episode: Episode) -> None:
    if task.is_image:
        from lerobot_drail.data.images import IMAGE_KEY, to_pil

        obs_frames = [{IMAGE_KEY: to_pil(obs)} for obs in episode.obs]
    else:
        obs_frames = [{"observation.state": obs} for obs in episode.obs]
    transition = NEXT_OBS_KEY in dataset.features
    for t in range(len(episode)):
        last = t == len(episode) - 1
        extra = (
            {NEXT_OBS_KEY: episode.next_obs[t], "next.truncated": episode.truncated[t : t + 1]}
            if transition
            else {}
        )
        dataset.add_frame(
            {
                **obs_frames[t],
                "action": episode.actions[t],
                "next.reward": episode.rewards[t : t + 1],
                "next.done": np.array([last]),
                "next.success": episode.success[t : t + 1],
                **extra,
                "task": task.description,
            }
        )
    dataset.save_episode()


@contextmanager
def _quiet_datasets() -> Iterator[None]:
    """Hides the progress bar of the `datasets.map` that every save_episode() runs."""
    import datasets

    enabled = datasets.is_progress_bar_enabled()
    datasets.disable_progress_bars()
    try:
        yield
    finally:
        if enabled:
            datasets.enable_progress_bars()


def keeps_episode(task: TaskSpec, episode: Episode) -> bool:
    """Whether a recorded episode is a demonstration: it reached the goal, or for return-judged
    tasks with `demo_min_return` it lasted the full horizon above that return; tasks with
    neither (e.g. Sine) keep every episode. `demo_length_bounds` (low, high) also require
    low < length < high."""
    if task.demo_length_bounds is not None:
        low, high = task.demo_length_bounds
        if not low < len(episode) < high:
            return False
    if task.success_metric:
        return bool(episode.success[-1])
    if task.demo_min_return is not None:
        return len(episode) == task.horizon and float(episode.rewards.sum()) > task.demo_min_return
    return True


def rollout(task: TaskSpec, env: Any, expert: Any, seed: int) -> Episode:
    """One episode of `expert` (reset / act) in `env` reset with `seed`."""
    obs, _ = env.reset(seed=seed)
    expert.reset(env, obs)
    expert_done = getattr(expert, "episode_done", None)
    low, high = env.action_space.low, env.action_space.high
    obs_list, act_list, rew_list, succ_list = [], [], [], []
    obs_dtype = np.uint8 if task.is_image else np.float32
    while True:
        obs = np.asarray(obs, dtype=obs_dtype)
        action = np.clip(np.asarray(expert.act(obs), dtype=np.float32), low, high).astype(np.float32)
        next_obs, reward, terminated, truncated, info = env.step(action)
        obs_list.append(obs)
        act_list.append(action)
        rew_list.append(reward)
        succ_list.append(bool(info.get("is_success", False)))
        obs = next_obs
        if terminated or truncated or (expert_done is not None and expert_done(obs)):
            break
    episode = Episode(
        obs=np.stack(obs_list),
        actions=np.stack(act_list),
        rewards=np.asarray(rew_list, dtype=np.float32),
        success=np.asarray(succ_list, dtype=bool),
    )
    obs_shape = tuple(task.image_shape) if task.is_image else (task.obs_dim,)
    if episode.obs.shape[1:] != obs_shape or episode.actions.shape[1] != task.action_dim:
        raise ValueError(
            f"task {task.name} declares obs shape {obs_shape} and action dim {task.action_dim} but its env "
            f"produced {episode.obs.shape[1:]}/{episode.actions.shape[1]}"
        )
    return episode


def _replace(tmp: Path, root: Path) -> None:
    """Atomically moves the finished dataset `tmp` onto `root` (replacing an old one)."""
    if not root.exists():
        tmp.rename(root)
        return
    old = root.parent / f".{root.name}.old-{os.getpid()}-{time.monotonic_ns()}"
    root.rename(old)
    try:
        tmp.rename(root)
    except BaseException:
        old.rename(root)
        raise
    shutil.rmtree(old, ignore_errors=True)


# --- dataset card ---------------------------------------------------------------------------

_DYNAMIC_CARD_KEYS = {
    "n_episodes",
    "n_frames",
    "attempts",
    "expert_success_rate",
    "expert_success_percent",
    "mean_episode_length",
    "episode_returns",
    "date",
}

_FALLBACK_CARD = """---
license: apache-2.0
task_categories:
- robotics
tags:
- LeRobot
- drail
- imitation-learning
---

# {repo_id}

Scripted-expert demonstrations for the `{task}` task of `lerobot_drail`
({description}), recorded with LeRobot {lerobot_version} on {date}.

- Episodes: {n_episodes} successful of {attempts} attempts (expert success rate {expert_success_rate})
- Frames: {n_frames} at {fps} fps; horizon {horizon}
- `observation.state` ({obs_dim}): {obs_names}
- `action` ({action_dim}): {action_names}

Regenerate with:

```bash
{command}
```
"""


def _card_template(task: TaskSpec) -> str:
    if task.dataset_card is None:
        return _FALLBACK_CARD
    path = cards_dir() / task.dataset_card
    if not path.is_file():
        raise FileNotFoundError(
            f"dataset card template {path} for task {task.name!r} is missing (expected in the repository's "
            "datasets_cards/ folder; is lerobot_drail installed in editable mode from the repository?)"
        )
    return path.read_text()


def fill_card(template: str, values: dict[str, Any], task: TaskSpec) -> str:
    """`template` (a datasets_cards/ file) with its placeholders filled from `values`."""
    _check_placeholders(template, set(values), task)
    return template.format_map(values)


def _check_placeholders(template: str, known: set[str], task: TaskSpec) -> None:
    fields = {
        name.split(".")[0].split("[")[0] for _, name, _, _ in string.Formatter().parse(template) if name
    }
    unknown = sorted(fields - known)
    if unknown:
        raise ValueError(
            f"dataset card template for task {task.name!r} uses unknown placeholders {unknown}; "
            f"known: {sorted(known)}"
        )


def task_card_values(task: TaskSpec, repo_id: str) -> dict[str, Any]:
    """The card placeholders every dataset of `task` shares, recorded or converted."""
    return {
        "repo_id": repo_id,
        "task": task.name,
        "description": task.description,
        "gym_id": task.gym_id,
        "robot_type": task.robot_type,
        "fps": task.fps,
        "horizon": task.horizon,
        "obs_dim": task.obs_dim,
        "action_dim": task.action_dim,
        "obs_names": ", ".join(task.obs_names),
        "action_names": ", ".join(task.action_names),
    }


def _static_card_values(
    task: TaskSpec,
    env: Any,
    expert: Any,
    repo_id: str,
    n_episodes: int,
    seed: int,
    env_options: dict[str, Any],
    expert_kwargs: dict | None,
    n_transitions: int | None = None,
) -> dict[str, Any]:
    from importlib.metadata import version

    start_cells = getattr(env.unwrapped, "start_cells", None)
    goal_cells = getattr(env.unwrapped, "goal_cells", None)
    action_noise = getattr(expert, "action_noise", (expert_kwargs or {}).get("action_noise"))
    command = [
        f"lerobot-drail-convert --task={task.name}",
        f"--repo_id={repo_id}",
        f"--n_episodes={n_episodes}" if n_transitions is None else f"--n_transitions={n_transitions}",
        f"--seed={seed}",
    ]
    if "coverage" in env_options:
        command.append(f"--coverage={env_options['coverage']}")
    if "noise" in env_options:
        command.append(f"--noise={env_options['noise']}")
    if action_noise is not None:
        command.append(f"--action_noise={action_noise}")
    if task.demo_min_return is not None:
        command.append(f"--min_return={task.demo_min_return:g}")
    return {
        **task_card_values(task, repo_id),
        "seed": seed,
        "options": ", ".join(f"{k}={v}" for k, v in env_options.items()) or "none",
        "coverage": env_options.get("coverage", "n/a"),
        "noise": env_options.get("noise", "n/a"),
        "start_cells": _cell_list(start_cells),
        "goal_cells": _cell_list(goal_cells),
        "n_coverage_cells": len(start_cells) if start_cells is not None else "n/a",
        "demo_length_bounds": (
            "{} < length < {}".format(*task.demo_length_bounds) if task.demo_length_bounds else "n/a"
        ),
        "action_noise": action_noise if action_noise is not None else "n/a",
        "expert_summary": getattr(expert, "summary", "n/a"),
        "demo_min_return": f"{task.demo_min_return:g}" if task.demo_min_return is not None else "n/a",
        "command": " ".join(command),
        "lerobot_version": version("lerobot"),
        "codebase_version": CODEBASE_VERSION,
    }


def _cell_list(cells: list[tuple[int, int]] | None) -> str:
    return ", ".join(f"({i}, {j})" for i, j in sorted(cells)) if cells is not None else "n/a"
