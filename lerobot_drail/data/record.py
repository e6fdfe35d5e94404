"""Record demonstrations straight into a LeRobotDataset v3 folder.

`record_expert_dataset` rolls out a task's scripted (or shipped RL) expert, keeps its successful
episodes (`keeps_episode`) and writes them with `lerobot_drail.data.writer` (atomically), with a
card from `lerobot_drail.data.cards`. `record_policy_dataset` does the same with any demonstrator
(a trained policy, `lerobot_drail.runs.demonstrator`) and the user's `EpisodeFilter`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import version
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from lerobot.datasets.dataset_metadata import CODEBASE_VERSION

from lerobot_drail.data import cards
from lerobot_drail.data.writer import Episode, add_episode, check_destination, new_dataset, write_atomically
from lerobot_drail.io.package_files import cards_dir

if TYPE_CHECKING:
    from lerobot_drail.tasks.registry import Expert, TaskSpec

POLICY_CARD = "policy.md"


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
    template = cards.card_template(task)

    env_options = task.env_options(options, record=True)
    env = task.make_env(**env_options)
    try:
        expert = task.make_expert(seed=seed, **(expert_kwargs or {}))
        card_values = cards.recorded_card_values(
            task, env, expert, repo_id, n_episodes, seed, env_options, expert_kwargs, n_transitions
        )
        cards.check_placeholders(template, set(card_values) | cards.DYNAMIC_CARD_KEYS, task)

        def write(tmp: Path) -> None:
            nonlocal kept, attempts
            kept, attempts = _record_into(tmp, task, env, expert, repo_id, n_episodes, seed, n_transitions)
            card = template.format_map({**card_values, **cards.recorded_counts(kept, attempts)})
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


def _record_into(
    tmp: Path,
    task: TaskSpec,
    env: Any,
    expert: Any,
    repo_id: str,
    n_episodes: int,
    seed: int,
    n_transitions: int | None = None,
    keep: Callable[[Episode], bool] | None = None,
    who: str | None = None,
) -> tuple[list[Episode], int]:
    """Writes the dataset into `tmp`; returns the kept episodes and the number of attempts.
    `keep` decides which episodes are demonstrations (default `keeps_episode`); `who` names the
    demonstrator in errors (default the task's expert)."""
    keep = keep or (lambda episode: keeps_episode(task, episode))
    who = who or f"the {task.name} expert"
    kept: list[Episode] = []
    max_attempts = 2 * n_episodes
    attempts = 0
    frames = 0

    def done() -> bool:
        return len(kept) >= n_episodes if n_transitions is None else frames >= n_transitions

    with new_dataset(tmp, task, repo_id) as dataset:
        while not done():
            if n_transitions is not None and attempts - len(kept) > max(n_episodes, len(kept)):
                raise ExpertFailedError(
                    f"{who} succeeded in only {len(kept)} of {attempts} episodes "
                    f"(fewer than half); cannot collect {n_transitions} transitions"
                )
            if n_transitions is None and len(kept) + (max_attempts - attempts) < n_episodes:
                raise ExpertFailedError(
                    f"{who} succeeded in only {len(kept)} of {attempts} episodes "
                    f"(fewer than half); cannot collect {n_episodes} successful demonstrations "
                    f"within {max_attempts} attempts"
                )
            episode = rollout(task, env, expert, seed + attempts)
            attempts += 1
            if not keep(episode):
                continue
            if n_transitions is not None and frames + len(episode) > n_transitions:
                episode = episode.head(n_transitions - frames)
            frames += len(episode)
            kept.append(episode)
            # Only kept episodes reach the writer, so no episode buffer is ever discarded.
            add_episode(dataset, task, episode)
    return kept, attempts


@dataclass(frozen=True)
class EpisodeFilter:
    """Which recorded episodes of a demonstrator are kept: those that reach the task's success
    at some step (`require_success`) and whose return is above `min_return` (when given)."""

    require_success: bool = False
    min_return: float | None = None

    def __call__(self, episode: Episode) -> bool:
        if self.require_success and not episode.success.any():
            return False
        return self.min_return is None or float(episode.rewards.sum()) > self.min_return

    def describe(self) -> str:
        rules = (["reach success"] if self.require_success else []) + (
            [f"have a return above {self.min_return:g}"] if self.min_return is not None else []
        )
        return "episodes that " + " and ".join(rules) if rules else "every episode"


def record_policy_dataset(
    task: TaskSpec,
    root: Path,
    repo_id: str,
    demonstrator: Expert,
    options: dict[str, Any],
    keep: EpisodeFilter,
    card_values: dict[str, Any],
    n_episodes: int | None = None,
    n_transitions: int | None = None,
    seed: int = 0,
    overwrite: bool = False,
    who: str = "the demonstrator",
) -> RecordSummary:
    """Roll out `demonstrator` (`reset` / `act`, e.g. a trained policy) in `task`'s env built with
    `options` and keep the episodes `keep` accepts, as `record_expert_dataset` does (episode k
    reset with `seed + k`, at most twice the episodes attempted; or a transition budget). The
    card is `datasets_cards/policy.md`, filled with `card_values` (the demonstrator, the
    command) and the counts."""
    root = Path(root)
    if n_episodes is not None and n_transitions is not None:
        raise ValueError("give either n_episodes or n_transitions, not both")
    if n_transitions is not None:
        n_episodes = -(-n_transitions // task.horizon)
    n_episodes = task.default_episodes if n_episodes is None else n_episodes
    check_destination(root, overwrite)
    template_path = cards_dir() / POLICY_CARD
    if not template_path.is_file():
        raise FileNotFoundError(f"dataset card template {template_path} is missing")
    template = template_path.read_text()
    values = {
        **cards.task_card_values(task, repo_id),
        "seed": seed,
        "options": ", ".join(f"{k}={v}" for k, v in options.items()) or "none",
        "episode_filter": keep.describe(),
        "expert_summary": getattr(demonstrator, "summary", "n/a"),
        "lerobot_version": version("lerobot"),
        "codebase_version": CODEBASE_VERSION,
        **card_values,
    }
    cards.check_placeholders(template, set(values) | cards.DYNAMIC_CARD_KEYS, task)
    env = task.make_env(**options)
    kept: list[Episode] = []
    attempts = 0
    try:

        def write(tmp: Path) -> None:
            nonlocal kept, attempts
            kept, attempts = _record_into(
                tmp, task, env, demonstrator, repo_id, n_episodes, seed, n_transitions, keep=keep,
                who=f"{who} (keeping {keep.describe()})",
            )  # fmt: skip
            card = template.format_map({**values, **cards.recorded_counts(kept, attempts)})
            (tmp / "README.md").write_text(card)

        write_atomically(root, write)
    finally:
        env.close()
    return RecordSummary(
        root=root,
        repo_id=repo_id,
        n_episodes=len(kept),
        n_frames=sum(len(ep) for ep in kept),
        attempts=attempts,
        expert_success_rate=len(kept) / attempts,
        options=options,
        seed=seed,
    )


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
    """One episode of `expert` (reset / act) in `env` reset with `seed`; it ends with the env's
    episode or after the step whose action the expert's `ends_episode()` calls its last."""
    obs, _ = env.reset(seed=seed)
    expert.reset(env, obs)
    ends_episode = getattr(expert, "ends_episode", None)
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
        if terminated or truncated or (ends_episode is not None and ends_episode()):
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
