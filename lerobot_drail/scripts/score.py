"""`lerobot-drail-score`: score every frame of a LeRobotDataset with a trained reward model and
write a copy of the dataset with the scores as a new column.

Examples:

    lerobot-drail-score --reward_model.path=outputs/main/maze_drail/checkpoints/last \
        --dataset.repo_id=lerobot_drail/maze_expert --output_root=outputs/datasets/maze_expert_scored
    lerobot-drail-score --reward_model.path=<run>/checkpoints/last/reward_model \
        --dataset.root=outputs/datasets/maze_random --output_root=outputs/datasets/maze_random_scored

`--reward_model.path` is a reward model folder (config.json + model.safetensors), a run or
checkpoint folder with a `reward_model/` inside, a local-hub repo id or a Hugging Face Hub repo
id. The copy (default repo id `<repo_id>_scored`) gets the column `score.<type>` (float32, one
value per frame; `--column` renames it), its statistics, and the source's card with a section
naming the model; the source dataset is not changed. The copy is written into a temporary
sibling folder and renamed onto `--output_root` once complete.

LeRobot's own `lerobot-score --plugin.discover_packages_path=lerobot_drail
--reward_model.path=<reward_model folder> --repo_id=... --root=...` uses the same scorer
(`lerobot_drail.rewards.scoring`) but stores the scores beside the dataset, in
`<root>/scores/<type>.parquet` (it imports no plugin by itself, hence the flag; any
`--<name>.discover_packages_path` works, but not under `--reward_model.`, whose arguments go to
the model's config).
"""

# No `from __future__ import annotations`: LeRobot's parser.wrap reads the config class from the
# real annotation of the wrapped function's first argument.
import contextlib
import io
import json
import logging
from dataclasses import dataclass, field
from datetime import UTC, datetime
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np
from lerobot.configs import parser
from lerobot.utils.constants import ACTION

from lerobot_drail.scripts._cli import cli_entry


@dataclass
class RewardModelRef:
    """Which reward model scores the frames."""

    # Reward model folder, run/checkpoint folder (its reward_model/), or repo id (required).
    path: str = ""
    # Torch device to run the model on.
    device: str = "cpu"


@dataclass
class DatasetRef:
    """The dataset to score (read only)."""

    # Dataset repo id; default local/<root folder name>.
    repo_id: str | None = None
    # Dataset folder; default $HF_LEROBOT_HOME/<repo_id>.
    root: str | None = None


@dataclass
class ScoreCommandConfig:
    """Options of `lerobot-drail-score`."""

    reward_model: RewardModelRef = field(default_factory=RewardModelRef)
    dataset: DatasetRef = field(default_factory=DatasetRef)
    # Folder of the scored copy (required; must differ from the source).
    output_root: str | None = None
    # Repo id of the copy; default <repo_id>_scored.
    output_repo_id: str | None = None
    # Name of the new column; default score.<reward model type>.
    column: str | None = None
    # Frames per reward-model call.
    batch_size: int = 256
    # Reward draws averaged per frame; default 8 for drail / diffail (stochastic), 1 otherwise.
    n_samples: int | None = None
    # Episode e is scored under torch seed `seed + e`.
    seed: int = 0
    # Replace an existing dataset at output_root (only once the new copy is complete).
    overwrite: bool = False
    # torch's intra-op threads while scoring. 1, as for training: an episode's batches are small,
    # and with more threads each op waits on threads that other processes hold (results/torch_threads/).
    torch_threads: int = 1
    # Local hub folder used to resolve repo ids (default $LEROBOT_DRAIL_HUB or ~/.cache/lerobot_drail/hub).
    hub_dir: str | None = None


def validate(cfg: ScoreCommandConfig) -> None:
    """Raises ValueError for options that cannot work; nothing is read or written before this."""
    if not cfg.reward_model.path:
        raise ValueError(
            "--reward_model.path is required (a reward model or checkpoint folder, or a repo id)"
        )
    if not cfg.dataset.repo_id and not cfg.dataset.root:
        raise ValueError("--dataset.repo_id or --dataset.root is required")
    if not cfg.output_root:
        raise ValueError("--output_root is required (the folder of the scored copy)")
    if cfg.batch_size < 1:
        raise ValueError(f"--batch_size must be >= 1, got {cfg.batch_size}")
    if cfg.torch_threads < 1:
        raise ValueError(f"--torch_threads must be >= 1, got {cfg.torch_threads}")
    if cfg.n_samples is not None and cfg.n_samples < 1:
        raise ValueError(f"--n_samples must be >= 1, got {cfg.n_samples}")
    if cfg.column is not None and (not cfg.column or "/" in cfg.column):
        raise ValueError(f"--column must be a non-empty name without '/', got {cfg.column!r}")


def resolve_reward_dir(path: str, hub_dir: str | None) -> Path:
    """The folder holding the reward model's config.json: `path` itself, or the `reward_model/`
    of a run, checkpoint or published repo."""
    from lerobot_drail.io.repos import resolve_pretrained
    from lerobot_drail.runs.checkpoint import REWARD_MODEL_DIR, resolve_checkpoint

    folder = resolve_pretrained(path, hub_dir)
    config = folder / "config.json"
    if config.is_file() and _is_reward_config(config):
        return folder
    if (folder / REWARD_MODEL_DIR / "config.json").is_file():
        return folder / REWARD_MODEL_DIR
    reward_dir = resolve_checkpoint(folder).reward_dir
    if reward_dir is None:
        raise FileNotFoundError(f"{path} has no reward model (no reward_model/ with a config.json)")
    return reward_dir


def _is_reward_config(path: Path) -> bool:
    from lerobot.configs import RewardModelConfig

    try:
        kind = json.loads(path.read_text()).get("type")
    except (OSError, ValueError):
        return False
    return kind in RewardModelConfig.get_known_choices()


def load_reward_model(reward_dir: Path, device: str) -> Any:
    """Our reward model at `reward_dir` on `device`, in eval mode."""
    from lerobot.configs import RewardModelConfig
    from lerobot.rewards.factory import make_reward_model

    from lerobot_drail.rewards.base import AdversarialRewardModel

    config = RewardModelConfig.from_pretrained(reward_dir)
    config.device = device
    with contextlib.redirect_stdout(io.StringIO()):  # LeRobot's loader prints "Loading weights ..."
        model = make_reward_model(config)
    if not isinstance(model, AdversarialRewardModel):
        raise ValueError(f"{reward_dir} is a {config.type!r} reward model, not one of lerobot_drail's")
    return model.eval()


def load_source(cfg: DatasetRef) -> Any:
    """The source LeRobotDataset (local folder, or downloaded into $HF_LEROBOT_HOME), checked
    by `lerobot_drail.data.load.check_dataset` before LeRobot reads it."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_drail.data.load import check_dataset, default_repo_id
    from lerobot_drail.io.repos import default_dataset_root

    root = Path(cfg.root).expanduser() if cfg.root else default_dataset_root(str(cfg.repo_id))
    repo_id = cfg.repo_id or default_repo_id(root)
    if cfg.root and not (root / "meta" / "info.json").is_file():
        raise FileNotFoundError(f"{root} is not a LeRobot dataset (no meta/info.json)")
    if (root / "meta" / "info.json").is_file():
        check_dataset(root)
    try:
        return LeRobotDataset(repo_id, root=root)
    except MemoryError:
        raise
    except Exception as e:  # a missing, partial or unreachable dataset
        raise ValueError(
            f"cannot load dataset {repo_id} from {root}: {' '.join(str(e).split())[:300]}"
        ) from None


def check_compatible(model: Any, dataset: Any, column: str) -> None:
    """Raises ValueError unless the dataset has the model's observation and action (same shapes)."""
    from lerobot_drail.rewards.base import _dataset_obs_shape

    features, config = dataset.meta.features, model.config
    key = config.obs_key
    if key not in features or ACTION not in features:
        raise ValueError(
            f"the {config.type} reward model reads {key!r} and {ACTION!r}; the dataset has {sorted(features)}"
        )
    obs_shape = tuple(_dataset_obs_shape(features))
    if obs_shape != tuple(config.obs_shape) or tuple(features[ACTION]["shape"]) != (config.action_dim,):
        raise ValueError(
            f"the {config.type} reward model takes {key} {tuple(config.obs_shape)} and action "
            f"({config.action_dim},); the dataset has {obs_shape} and {tuple(features[ACTION]['shape'])}"
        )
    if column in features:
        raise ValueError(f"the dataset already has a column {column!r}; choose another with --column")


def score_frames(scorer: Any, dataset: Any) -> np.ndarray:
    """Scores of every frame in dataset order (float32 (N,)), with a progress bar."""
    from tqdm import tqdm

    scores = np.full(dataset.meta.total_frames, np.nan, dtype=np.float32)
    with tqdm(total=len(scores), desc=f"scoring with {scorer.name}", unit="frame") as bar:
        for episode_index in range(dataset.meta.total_episodes):
            episode = dataset.meta.episodes[episode_index]
            start = int(episode["dataset_from_index"])
            signals = scorer.score_episode(dataset, episode_index)
            values = signals.signals["reward"]
            scores[start + signals.frame_indices] = values
            bar.update(len(values))
    if not np.isfinite(scores).all():
        raise ValueError("the reward model gave a non-finite score (NaN/Inf) for some frames")
    return scores


def write_scored_copy(
    dataset: Any,
    scores: np.ndarray,
    column: str,
    root: Path,
    repo_id: str,
    card_section: str,
    overwrite: bool,
) -> None:
    """The copy of `dataset` with `column` = `scores` (and its stats, and the card), atomically at `root`."""
    from lerobot.datasets.compute_stats import get_feature_stats
    from lerobot.datasets.dataset_tools import add_features

    from lerobot_drail.data.writer import write_atomically

    feature = {"dtype": "float32", "shape": (1,), "names": None}

    def write(tmp: Path) -> None:
        add_features(dataset, {column: (scores, feature)}, output_dir=tmp, repo_id=repo_id)
        stats_path = tmp / "meta" / "stats.json"
        stats = json.loads(stats_path.read_text()) if stats_path.is_file() else {}
        column_stats = get_feature_stats(scores[:, None].astype(np.float64), axis=0, keepdims=False)
        stats[column] = {k: np.asarray(v).tolist() for k, v in column_stats.items()}
        stats_path.write_text(json.dumps(stats, indent=4))
        source_card = Path(dataset.root) / "README.md"
        card = source_card.read_text() if source_card.is_file() else f"# {repo_id}\n"
        (tmp / "README.md").write_text(card.rstrip() + "\n\n" + card_section)

    write_atomically(root, write)


def card_section(
    column: str, model: Any, reward_dir: Path, scorer: Any, scores: np.ndarray, source: str
) -> str:
    """The card's section on the scores."""
    return (
        f"## Scores: `{column}`\n\n"
        f"Every frame scored by `lerobot-drail-score` ({datetime.now(UTC).date().isoformat()}, lerobot_drail "
        f"{version('lerobot_policy_drail')}, LeRobot {version('lerobot')}) with the `{model.config.type}` reward "
        f"model `{reward_dir}`: its `predict_reward` of each (observation, action), the mean of "
        f"{scorer.n_samples} draw(s), torch seed {scorer.seed} + episode index. Higher is more expert-like.\n"
        f"Source dataset: `{source}`. Scores: mean {scores.mean():.4g}, std {scores.std():.4g}, "
        f"min {scores.min():.4g}, max {scores.max():.4g} over {len(scores)} frames.\n"
    )


@parser.wrap()
def score(cfg: ScoreCommandConfig) -> None:
    """Scores the dataset of `cfg` and writes the scored copy."""
    import lerobot_drail  # noqa: F401  (registers the reward model types)
    from lerobot_drail.blocks.nn import torch_threads
    from lerobot_drail.data.writer import check_destination
    from lerobot_drail.rewards.scoring import make_adversarial_frame_scorer

    validate(cfg)
    logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)
    output_root = Path(cfg.output_root).expanduser()
    check_destination(output_root, cfg.overwrite)
    reward_dir = resolve_reward_dir(cfg.reward_model.path, cfg.hub_dir)
    model = load_reward_model(reward_dir, cfg.reward_model.device)
    dataset = load_source(cfg.dataset)
    source_root = Path(dataset.root).resolve()
    if output_root.resolve() == source_root:
        raise ValueError(f"--output_root must differ from the dataset's folder {source_root}")
    column = cfg.column or f"score.{model.config.type}"
    check_compatible(model, dataset, column)
    scorer = make_adversarial_frame_scorer(
        model, batch_size=cfg.batch_size, n_samples=cfg.n_samples, seed=cfg.seed
    )
    with torch_threads(cfg.torch_threads):
        scores = score_frames(scorer, dataset)
    repo_id = cfg.output_repo_id or f"{dataset.repo_id}_scored"
    section = card_section(column, model, reward_dir, scorer, scores, f"{dataset.repo_id} ({source_root})")
    write_scored_copy(dataset, scores, column, output_root, repo_id, section, cfg.overwrite)
    print(
        f"wrote {output_root}\n"
        f"  repo_id: {repo_id}  column: {column} ({len(scores)} frames, {dataset.meta.total_episodes} episodes)\n"
        f"  scores: mean {scores.mean():.4f}  std {scores.std():.4f}  min {scores.min():.4f}  max {scores.max():.4f}\n"
        f"load it with:\n"
        f"  LeRobotDataset({repo_id!r}, root={str(output_root)!r})"
    )


main = cli_entry(score)


if __name__ == "__main__":
    main()
