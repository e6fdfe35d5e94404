"""Expert datasets as LeRobotDataset v3 folders: their schema and an atomic writer.

A dataset is written into a temporary sibling folder and renamed onto its root only once it is
complete (parquet closed, metadata finalized, card written), so the root is never half-written.
The recorder (`lerobot_drail.data.record`) and the converters (`lerobot_drail.data.original`,
`lerobot_drail.data.minari_source`) write through `write_atomically` / `new_dataset`.
"""

from __future__ import annotations

import os
import shutil
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from lerobot.utils.constants import ACTION, DONE, OBS_STATE, REWARD, SUCCESS, TASK, TRUNCATED

from lerobot_drail.io.files import reporting_full_disk

if TYPE_CHECKING:
    from lerobot_drail.tasks.registry import TaskSpec

NEXT_OBS_KEY = "next." + OBS_STATE
OVERWRITE_FLAG = "--overwrite=true"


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
            OBS_STATE: {"dtype": "float32", "shape": (task.obs_dim,), "names": list(task.obs_names)}
        }
    features = {
        **obs_feature,
        ACTION: {"dtype": "float32", "shape": (task.action_dim,), "names": list(task.action_names)},
        REWARD: {"dtype": "float32", "shape": (1,), "names": None},
        DONE: {"dtype": "bool", "shape": (1,), "names": None},
        SUCCESS: {"dtype": "bool", "shape": (1,), "names": None},
    }
    if transitions:
        if task.is_image:
            raise ValueError(f"transitions are stored for vector tasks only, not for {task.name}")
        features[NEXT_OBS_KEY] = {**obs_feature[OBS_STATE]}
        features[TRUNCATED] = {"dtype": "bool", "shape": (1,), "names": None}
    return features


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
        with new_dataset(tmp, task, repo_id, transitions) as dataset:
            for episode in episodes:
                add_episode(dataset, task, episode)
        (tmp / "README.md").write_text(card)

    write_atomically(root, write)


def write_atomically(root: Path, write: Callable[[Path], None]) -> None:
    """Runs `write(tmp)` on a temporary sibling of `root`, checks what it wrote as the loaders
    will (`lerobot_drail.data.load.check_dataset`), then renames it onto `root`; on any
    failure neither the temporary folder nor parents created for it are left behind, and a
    write that runs out of space is one `NoSpaceError` naming `root`."""
    from lerobot_drail.data.load import check_dataset

    created_parents = [p for p in reversed(root.parents) if not p.exists()]
    kept = f"the dataset at {root} is unchanged" if root.exists() else f"nothing was written to {root}"
    root.parent.mkdir(parents=True, exist_ok=True)
    tmp = root.parent / f".{root.name}.tmp-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        with reporting_full_disk(f"dataset {root}", kept):
            write(tmp)
        check_dataset(tmp)  # what the loaders will accept, before it replaces anything
        _replace(tmp, root)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        for parent in reversed(created_parents):
            if parent.is_dir() and not any(parent.iterdir()):
                parent.rmdir()
        raise


def check_destination(root: Path, overwrite: bool) -> None:
    """Refuses (FileExistsError) to write over `root` unless `overwrite`, and to replace
    anything but a LeRobot dataset or an empty folder even then."""
    if not root.exists():
        return
    if not overwrite:
        raise FileExistsError(f"{root} already exists; pass {OVERWRITE_FLAG} to replace it")
    # Refuse to replace anything that is not a dataset (a typo in --root must not delete a folder).
    if not root.is_dir() or not ((root / "meta" / "info.json").is_file() or not any(root.iterdir())):
        raise FileExistsError(f"{root} exists and is not a LeRobot dataset; refusing to overwrite it")


@contextmanager
def new_dataset(tmp: Path, task: TaskSpec, repo_id: str, transitions: bool = False) -> Iterator[Any]:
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


def add_episode(dataset: Any, task: TaskSpec, episode: Episode) -> None:
    if task.is_image:
        from lerobot_drail.data.images import IMAGE_KEY, to_pil

        obs_frames = [{IMAGE_KEY: to_pil(obs)} for obs in episode.obs]
    else:
        obs_frames = [{OBS_STATE: obs} for obs in episode.obs]
    transition = NEXT_OBS_KEY in dataset.features
    for t in range(len(episode)):
        last = t == len(episode) - 1
        extra = (
            {NEXT_OBS_KEY: episode.next_obs[t], TRUNCATED: episode.truncated[t : t + 1]} if transition else {}
        )
        dataset.add_frame(
            {
                **obs_frames[t],
                ACTION: episode.actions[t],
                REWARD: episode.rewards[t : t + 1],
                DONE: np.array([last]),
                SUCCESS: episode.success[t : t + 1],
                **extra,
                TASK: task.description,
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
