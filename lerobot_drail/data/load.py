"""Load an expert LeRobotDataset v3 folder into tensors, in one pass, after checking it.

The parquet files are read directly with pyarrow, which needs neither LeRobot's reader nor the
network. The layout read is the one `LeRobotDataset` writes (`meta/info.json`,
`meta/episodes/chunk-*/file-*.parquet`, `data/chunk-*/file-*.parquet`).

`check_dataset` checks a dataset before anything is computed on it, vectorised over the
columns it reads (the observation, `action`, `episode_index`, `index` and, when trimming,
`next.success`): `meta/info.json` must declare features, frame and episode counts that its data
can hold (frames decoding to at most `DECODED_RATIO` times the data files' bytes); the footer
and page headers of every parquet file (data, episodes, tasks), for all their columns, must stay
inside the file's bytes (`lerobot_drail.data.parquet_pages`, before arrow or LeRobot decodes
anything); every data file must hold the columns `meta/info.json` declares (all but videos)
and no others; every column read must have the dtype and shape `meta/info.json` declares, no nulls,
and finite values; `index` must number the frames 0..N-1; and every frame's `episode_index` must
be the episode `meta/episodes` places it in. Anything else is one `DatasetError` naming the file
and the column. `lerobot-drail-train` (through `load_expert_transitions`), `lerobot-drail-score`
and the converters' verification of what they wrote all check through it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import torch
from lerobot.datasets.dataset_metadata import CODEBASE_VERSION
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_drail.data.images import IMAGE_KEY, decode_images
from lerobot_drail.data.parquet_pages import (
    DECODED_RATIO,
    MIN_DECODED_BYTES,
    PageBoundsError,
    check_file_pages,
)
from lerobot_drail.io.files import one_line

if TYPE_CHECKING:
    from lerobot_drail.tasks.registry import TaskSpec


SUCCESS_KEY = "next.success"
EPISODE_COLUMNS = ("episode_index", "dataset_from_index", "dataset_to_index")
_ARROW_TYPES = {"float32": pa.float32(), "float64": pa.float64(), "int64": pa.int64(), "bool": pa.bool_()}
_ITEM_BYTES = {"float32": 4, "float64": 8, "int64": 8, "bool": 1, "image": 1}


class DatasetError(ValueError):
    """An expert dataset folder is missing, malformed or does not match the task."""


@dataclass
class ExpertTransitions:
    """Expert (state, action) pairs, concatenated over episodes in recording order."""

    obs: torch.Tensor  # [N, obs_dim] float32; pixel tasks: [N, C, H, W] uint8
    actions: torch.Tensor  # [N, action_dim] float32
    episode_index: torch.Tensor  # [N] int64, the dataset's episode index of each transition
    n_episodes: int
    root: Path | None = None
    repo_id: str | None = None
    fps: int | None = None

    def __len__(self) -> int:
        return self.obs.shape[0]


@dataclass
class CheckedDataset:
    """A dataset's frames as `check_dataset` read and checked them, in `index` order."""

    root: Path
    info: dict[str, Any]
    obs_key: str
    obs: np.ndarray  # [N, obs_dim] float32; pixel tasks: [N, C, H, W] uint8
    actions: np.ndarray  # [N, action_dim] float32
    episode_index: np.ndarray  # [N] int64
    success: np.ndarray | None  # [N] bool, when read


def default_repo_id(root: Path | str) -> str:
    """The repo id used for a local dataset folder when none is given."""
    return f"local/{Path(root).resolve().name}"


def load_expert_transitions(
    root: Path | str,
    task: TaskSpec | None = None,
    repo_id: str | None = None,
    trim_at_success: bool = True,
    max_transitions: int | None = None,
    fraction: float = 1.0,
    fraction_seed: int = 0,
) -> ExpertTransitions:
    """Read the expert dataset at `root` into tensors (checked by `check_dataset` first).

    With `trim_at_success`, each episode is cut after its first frame whose `next.success` is
    true (that frame included) and episodes that never succeed are dropped; otherwise the data
    is returned as recorded. `max_transitions` keeps the first N transitions (after trimming).
    With `task`, the observation and action dims are checked against it. A dataset with an
    `observation.image` feature (a pixel task) gives uint8 [N, C, H, W] observations, decoded
    from its embedded PNGs (`lerobot_drail.data.images`). `repo_id` (default:
    derived from the folder name) is only recorded in the result. Raises `DatasetError`.
    """
    root = Path(root)
    if max_transitions is not None and max_transitions <= 0:
        raise DatasetError(f"max_transitions must be positive, got {max_transitions}")
    check_fraction(fraction)
    data = check_dataset(root, task, with_success=trim_at_success)
    episode = data.episode_index
    keep = np.ones(len(episode), dtype=bool)
    if trim_at_success:
        keep = _until_first_success(episode, data.success)
    if max_transitions is not None:
        keep &= np.cumsum(keep) <= max_transitions
    if fraction < 1.0:
        kept = np.flatnonzero(keep)
        chosen = np.random.default_rng(fraction_seed).permutation(len(kept))[: int(len(kept) * fraction)]
        keep = np.zeros_like(keep)
        keep[kept[chosen]] = True
    if not keep.any():
        why = " (no episode ever reaches next.success)" if trim_at_success else ""
        raise DatasetError(f"dataset {root} has no transitions left after trimming{why}")

    episode = episode[keep]
    fps = data.info.get("fps")
    return ExpertTransitions(
        obs=torch.from_numpy(data.obs[keep]),
        actions=torch.from_numpy(data.actions[keep]),
        episode_index=torch.from_numpy(episode),
        n_episodes=int(len(np.unique(episode))),
        root=root,
        repo_id=repo_id or default_repo_id(root),
        fps=fps if isinstance(fps, int) else None,
    )


def check_dataset(
    root: Path | str, task: TaskSpec | None = None, with_success: bool = False
) -> CheckedDataset:
    """Check the dataset at `root` (see the module docstring) and return its frames; with
    `task`, its observation and action shapes must be the task's; with `with_success`, it must
    have `next.success`. Raises `DatasetError` naming the file and the column."""
    root = Path(root)
    info = _read_info(root, task)
    features = info["features"]
    is_image = task.is_image if task is not None else IMAGE_KEY in features and OBS_STATE not in features
    obs_key = IMAGE_KEY if is_image else OBS_STATE
    required = [obs_key, ACTION, "episode_index", "index"] + ([SUCCESS_KEY] if with_success else [])
    missing = [key for key in required if key not in features]
    if missing:
        raise DatasetError(
            f"dataset {root} lacks the required feature(s) {', '.join(missing)} "
            f"(it has {', '.join(sorted(features)) or 'none'})"
        )
    for key, dtypes in (
        (obs_key, ("image",) if is_image else ("float32", "float64")),
        (ACTION, ("float32", "float64")),
        ("episode_index", ("int64",)),
        ("index", ("int64",)),
        (SUCCESS_KEY, ("bool",)),
    ):
        if key in required and features[key].get("dtype") not in dtypes:
            raise DatasetError(
                f"{root / 'meta' / 'info.json'} declares {key} of dtype {features[key].get('dtype')!r}, "
                f"expected {' or '.join(dtypes)}"
            )

    image_shape = _image_shape(root, features, task) if is_image else None
    shapes = {
        key: image_shape if key == IMAGE_KEY else _feature_shape(root, features, key) for key in required
    }
    if task is not None:
        check_dims(root, task, None if is_image else shapes[OBS_STATE][0], shapes[ACTION][0])
    files = sorted((root / "data").glob("*/*.parquet"))
    if not files:
        raise DatasetError(f"dataset {root} has no data files (data/*/*.parquet)")
    frames = info["total_frames"]
    frame_bytes = sum(int(np.prod(shapes[key])) * _ITEM_BYTES[features[key]["dtype"]] for key in required)
    data_bytes = sum(f.stat().st_size for f in files)
    if frames * frame_bytes > max(MIN_DECODED_BYTES, DECODED_RATIO * data_bytes):
        raise DatasetError(
            f"{root / 'meta' / 'info.json'} declares {frames} frames of {frame_bytes} bytes, more than its "
            f"data files' {data_bytes} bytes can hold"
        )
    opened = [_open_checked(f, required, features, shapes) for f in files]
    rows = sum(parquet.metadata.num_rows for parquet in opened)
    if rows != frames:
        raise DatasetError(
            f"dataset {root} is incomplete: {root / 'meta' / 'info.json'} declares {frames} frames but its data "
            f"files hold {rows}"
        )
    tables = [
        _read_checked(f, parquet, required, features, shapes)
        for f, parquet in zip(files, opened, strict=True)
    ]
    try:
        table = pa.concat_tables(tables)
    except pa.ArrowInvalid as e:
        raise DatasetError(
            f"dataset {root}: its data files disagree on their columns ({one_line(e)[:200]})"
        ) from None
    file_of_row = np.repeat(np.arange(len(files)), [t.num_rows for t in tables])
    index = table.column("index").to_numpy()
    order = np.argsort(index, kind="stable")
    misplaced = np.flatnonzero(index[order] != np.arange(rows))
    if len(misplaced):
        frame = order[misplaced[0]]
        raise DatasetError(
            f"{files[file_of_row[frame]]}: column index does not number the frames 0..{rows - 1} "
            f"(index {int(index[frame])} where {int(misplaced[0])} belongs)"
        )
    if not (order == np.arange(rows)).all():
        table, file_of_row = table.take(pa.array(order)), file_of_row[order]
    episode = table.column("episode_index").to_numpy()
    _check_episodes(root, info, episode, files, file_of_row)
    _check_tasks(root)

    if is_image:
        try:
            obs = decode_images(table.column(IMAGE_KEY), image_shape)
        except ValueError as e:
            raise DatasetError(f"dataset {root} has unreadable {IMAGE_KEY} frames: {e}") from None
    else:
        obs = _matrix(table, OBS_STATE, shapes[OBS_STATE][0])
    success = None
    if with_success:
        success = table.column(SUCCESS_KEY).combine_chunks()
        success = (success.flatten() if _is_list(success.type) else success).to_numpy(zero_copy_only=False)
    return CheckedDataset(
        root=root,
        info=info,
        obs_key=obs_key,
        obs=obs,
        actions=_matrix(table, ACTION, shapes[ACTION][0]),
        episode_index=episode.astype(np.int64),
        success=None if success is None else success.astype(bool),
    )


def check_dims(root: Path, task: TaskSpec, obs_dim: int | None, action_dim: int) -> None:
    """Raises one DatasetError naming every feature whose dim differs from what `task`'s env
    gives (`observation.state`) or takes (`action`); `obs_dim` None for a pixel task."""
    wrong = []
    if obs_dim is not None and obs_dim != task.obs_dim:
        wrong.append(
            f"{OBS_STATE} has dim {obs_dim} where the env gives {task.obs_dim} ({describe_names(task.obs_names)})"
        )
    if action_dim != task.action_dim:
        wrong.append(
            f"{ACTION} has dim {action_dim} where the env takes {task.action_dim} "
            f"({describe_names(task.action_names)})"
        )
    if wrong:
        raise DatasetError(
            f"dataset {root} does not match task {task.name}: {'; '.join(wrong)}. Its frames must be "
            "the env's own observations and actions (record them with lerobot-drail-convert "
            f"--task={task.name})"
        )


def actions_outside_bounds(
    actions: np.ndarray, low: np.ndarray, high: np.ndarray, tolerance: float = 1e-3
) -> str | None:
    """What lies outside the env's action box (by more than `tolerance` of each dim's width), as
    one sentence naming the dims and their recorded ranges; None when every action is inside.
    The env clips such actions, while the discriminator sees them as recorded: usually a sign of
    actions in other units (normalised, degrees) than the env's."""
    low, high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
    slack = tolerance * np.where(np.isfinite(high - low), high - low, 0.0)
    lo, hi = actions.min(axis=0), actions.max(axis=0)
    dims = np.flatnonzero((lo < low - slack) | (hi > high + slack))
    if not len(dims):
        return None
    ranges = ", ".join(
        f"action[{d}] in [{lo[d]:.3g}, {hi[d]:.3g}] (env [{low[d]:.3g}, {high[d]:.3g}])" for d in dims[:6]
    )
    more = f" and {len(dims) - 6} more dims" if len(dims) > 6 else ""
    return (
        f"its actions leave the env's action bounds: {ranges}{more}; the env clips them, the "
        "discriminator sees them as recorded (actions in other units than the env's?)"
    )


def describe_names(names: tuple[str, ...] | list[str]) -> str:
    """Feature names, a run `key_0 .. key_{n-1}` written as `key (n)`: `observation (4) +
    desired_goal (2)`; at most eight blocks, then how many more."""
    blocks: list[list[Any]] = []  # [stem, count]
    for name in names:
        stem, _, index = name.rpartition("_")
        if stem and index.isdigit() and blocks and blocks[-1][0] == stem and int(index) == blocks[-1][1]:
            blocks[-1][1] += 1
        elif stem and index == "0":
            blocks.append([stem, 1])
        else:
            blocks.append([name, 0])
    parts = [f"{stem} ({n})" if n else stem for stem, n in blocks]
    shown = parts[:8] + ([f"{len(parts) - 8} more"] if len(parts) > 8 else [])
    return " + ".join(shown) if all(n for _, n in blocks) else ", ".join(shown)


def check_fraction(fraction: float) -> float:
    """`fraction` as a float, or DatasetError unless 0 < fraction <= 1."""
    fraction = float(fraction)
    if not 0.0 < fraction <= 1.0:
        raise DatasetError(f"fraction must be in (0, 1], got {fraction}")
    return fraction


def _image_shape(root: Path, features: dict, task: TaskSpec | None) -> tuple[int, int, int]:
    """The (H, W, C) shape of the image feature, checked against the task's (C, H, W)."""
    feature = features[IMAGE_KEY]
    shape = feature.get("shape")
    if feature.get("dtype") != "image" or not _is_shape(shape) or len(shape) != 3:
        raise DatasetError(
            f"dataset {root} has {IMAGE_KEY} of dtype {feature.get('dtype')!r} and shape {shape}, expected an (H, W, C) image"
        )
    shape = tuple(int(v) for v in shape)
    if task is not None:
        c, h, w = task.image_shape
        if shape != (h, w, c):
            raise DatasetError(
                f"dataset {root} has {IMAGE_KEY} of shape {shape} but task {task.name} expects {(h, w, c)}"
            )
    return shape


def _read_info(root: Path, task: TaskSpec | None) -> dict:
    if not root.is_dir():
        task_name = task.name if task is not None else "maze"
        raise DatasetError(
            f"no dataset at {root}; create one with lerobot-drail-convert --task={task_name} --root={root}"
        )
    info_path = root / "meta" / "info.json"
    if not info_path.is_file():
        raise DatasetError(f"{root} is not a LeRobot v3 dataset (no meta/info.json)")
    try:
        info = json.loads(info_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DatasetError(f"{info_path} is not valid JSON: {e}") from None
    version = info.get("codebase_version") if isinstance(info, dict) else None
    if version != CODEBASE_VERSION:
        raise DatasetError(
            f"{root} is not a LeRobot v3 dataset (codebase_version {version!r}, expected {CODEBASE_VERSION!r})"
        )
    features = info.get("features")
    if not isinstance(features, dict) or not all(isinstance(f, dict) for f in features.values()):
        raise DatasetError(
            f"{info_path}: features is not a mapping of feature names to their dtype and shape"
        )
    for key in ("total_frames", "total_episodes"):
        if not _is_count(info.get(key)):
            raise DatasetError(f"{info_path}: {key} is {info.get(key)!r}, expected a count")
    return info


def _is_count(value: Any) -> bool:
    return type(value) is int and value >= 0


def _is_shape(shape: Any) -> bool:
    return isinstance(shape, list | tuple) and bool(shape) and all(type(n) is int and n > 0 for n in shape)


def _feature_shape(root: Path, features: dict, key: str) -> tuple[int, ...]:
    """A vector feature's shape, (dim,) (scalars are (1,))."""
    shape = features[key].get("shape")
    if not _is_shape(shape) or len(shape) != 1:
        raise DatasetError(f"dataset {root} has {key} of shape {shape}, expected a 1-D vector")
    return (shape[0],)


def _is_list(arrow_type: pa.DataType) -> bool:
    return (
        pa.types.is_list(arrow_type)
        or pa.types.is_large_list(arrow_type)
        or pa.types.is_fixed_size_list(arrow_type)
    )


def _column_type_problem(arrow_type: pa.DataType, dtype: str, shape: tuple[int, ...]) -> str | None:
    """Why a parquet column of `arrow_type` cannot hold a feature of `dtype` and `shape` (None
    when it can): a vector of dim d is a list of d values (a fixed-size list, or a scalar for
    d = 1); an image a struct of its PNG `bytes`."""
    if dtype == "image":
        ok = pa.types.is_struct(arrow_type) and arrow_type.get_field_index("bytes") >= 0
        ok = ok and pa.types.is_binary(arrow_type.field("bytes").type)
        return None if ok else f"is {arrow_type}, not an image (a struct of PNG bytes)"
    expected = _ARROW_TYPES[dtype]
    if _is_list(arrow_type):
        value_type = arrow_type.value_type
        if pa.types.is_fixed_size_list(arrow_type) and arrow_type.list_size != shape[0]:
            return f"holds lists of {arrow_type.list_size} values, but meta/info.json declares shape {shape}"
    elif shape == (1,):
        value_type = arrow_type
    else:
        return f"is {arrow_type}, not lists of {shape[0]} {dtype} values"
    if value_type != expected:
        return f"holds {value_type} values, but meta/info.json declares {dtype}"
    return None


def _parquet_file(path: Path) -> pq.ParquetFile:
    """`path` opened (its footer read, nothing decoded); one `DatasetError` if it is not parquet."""
    try:
        parquet = pq.ParquetFile(path)
        parquet.schema_arrow  # noqa: B018 (reads and checks the schema)
    except (pa.ArrowMemoryError, MemoryError):
        raise
    except (pa.ArrowException, OSError, ValueError) as e:
        raise DatasetError(f"{path} is not a readable parquet file: {one_line(e)[:200]}") from None
    return parquet


def _check_pages(path: Path, parquet: pq.ParquetFile, values_per_row: dict[str, int] | None = None) -> None:
    """Every chunk and page of `parquet` inside the file's bytes (`parquet_pages`), else one
    `DatasetError`."""
    try:
        check_file_pages(str(path), parquet, values_per_row)
    except PageBoundsError as e:
        raise DatasetError(f"refusing {path}: {e}") from None


def _open_checked(
    path: Path, columns: list[str], features: dict, shapes: dict[str, tuple[int, ...]]
) -> pq.ParquetFile:
    """The data file `path`: its columns those `features` declares (but videos), the `columns`
    read with their declared dtype and shape, and all chunks and pages inside the file's bytes
    (nothing is decoded)."""
    parquet = _parquet_file(path)
    schema = parquet.schema_arrow
    # LeRobot reads every feature but videos from the data files, with the declared types.
    stored = [key for key, feature in features.items() if feature.get("dtype") != "video"]
    for key in [*columns, *stored]:
        if schema.get_field_index(key) < 0:
            raise DatasetError(f"{path} lacks the column {key} that meta/info.json declares")
    undeclared = [name for name in schema.names if name not in features]
    if undeclared:
        raise DatasetError(f"{path} has the column {undeclared[0]}, which meta/info.json does not declare")
    for key in columns:
        arrow_type = schema.field(key).type
        problem = _column_type_problem(arrow_type, features[key]["dtype"], shapes[key])
        if problem:
            raise DatasetError(f"{path}: column {key} {problem}")
    _check_pages(path, parquet, {key: shapes[key][0] for key in columns if _is_list(schema.field(key).type)})
    return parquet


def _read_checked(
    path: Path,
    parquet: pq.ParquetFile,
    columns: list[str],
    features: dict,
    shapes: dict[str, tuple[int, ...]],
) -> pa.Table:
    """The `columns` of the checked data file `path`: no nulls, the declared number of values
    in every row, finite float values."""
    try:
        table = parquet.read(columns=columns)
    except (pa.ArrowMemoryError, MemoryError):
        raise
    except (pa.ArrowException, OSError, ValueError) as e:
        raise DatasetError(f"{path} has unreadable data: {one_line(e)[:200]}") from None
    combined = {key: table.column(key).combine_chunks() for key in columns}  # each column once
    flat = {key: column.flatten() if _is_list(column.type) else column for key, column in combined.items()}
    for key, column in combined.items():
        missing = (
            column.null_count
            + (column.field("bytes") if features[key]["dtype"] == "image" else flat[key]).null_count
        )
        if missing:
            raise DatasetError(f"{path}: column {key} has {missing} missing values")
    index = combined["index"].to_numpy()
    for key, column in combined.items():
        values = flat[key]
        if pa.types.is_list(column.type) or pa.types.is_large_list(column.type):
            lengths = pc.list_value_length(column).to_numpy(zero_copy_only=False)
            wrong = np.flatnonzero(lengths != shapes[key][0])
            if len(wrong):
                raise DatasetError(
                    f"{path}: column {key} has a row of {int(lengths[wrong[0]])} values where meta/info.json "
                    f"declares {shapes[key][0]} (index {index[int(wrong[0])]})"
                )
        if pa.types.is_floating(values.type):
            finite = np.isfinite(values.to_numpy(zero_copy_only=False)).reshape(len(column), -1).all(axis=1)
            if not finite.all():
                bad = np.flatnonzero(~finite)
                raise DatasetError(
                    f"{path} has NaN/Inf values in {key} ({len(bad)} frames, first at index {index[int(bad[0])]})"
                )
    return table


def _check_episodes(
    root: Path, info: dict, episode: np.ndarray, files: list[Path], file_of_row: np.ndarray
) -> None:
    """Every frame's `episode_index` is the episode `meta/episodes` places it in (each episode
    `dataset_from_index`..`dataset_to_index`, together tiling the frames), and the episodes are
    the `total_episodes` of `meta/info.json`."""
    episode_files = sorted((root / "meta" / "episodes").glob("*/*.parquet"))
    if not episode_files:
        raise DatasetError(f"dataset {root} has no episodes metadata (meta/episodes/*/*.parquet)")
    tables = []
    for path in episode_files:
        parquet = _parquet_file(path)
        for key in EPISODE_COLUMNS:
            field = parquet.schema_arrow.field(key) if key in parquet.schema_arrow.names else None
            if field is None or field.type != pa.int64():
                what = "lacks the column" if field is None else f"has {field.type} in the column"
                raise DatasetError(f"{path} {what} {key} (expected int64)")
        _check_pages(path, parquet)
        try:
            tables.append(parquet.read(columns=list(EPISODE_COLUMNS)))
        except (pa.ArrowMemoryError, MemoryError):
            raise
        except (pa.ArrowException, OSError, ValueError) as e:
            raise DatasetError(f"{path} is not a readable parquet file: {one_line(e)[:200]}") from None
    table = pa.concat_tables(tables)
    columns = {key: table.column(key).to_numpy(zero_copy_only=False) for key in EPISODE_COLUMNS}
    where = f"{root / 'meta' / 'episodes'}"
    for path, part in zip(episode_files, tables, strict=True):
        if any(part.column(key).null_count for key in EPISODE_COLUMNS):
            raise DatasetError(f"{path}: its columns {', '.join(EPISODE_COLUMNS)} have missing values")
    file_of_episode = np.repeat(np.arange(len(episode_files)), [part.num_rows for part in tables])
    if table.num_rows != info["total_episodes"]:
        raise DatasetError(
            f"{root / 'meta' / 'info.json'} declares {info['total_episodes']} episodes but {where} lists "
            f"{table.num_rows}"
        )
    order = np.argsort(columns["dataset_from_index"], kind="stable")
    start, stop = columns["dataset_from_index"][order], columns["dataset_to_index"][order]
    tiles = np.concatenate([[0], stop[:-1]]) if len(stop) else np.zeros(0, dtype=np.int64)
    broken = np.flatnonzero((start != tiles) | (stop <= start))
    if len(stop) == 0 or len(broken) or stop[-1] != len(episode):
        at = int(broken[0]) if len(broken) else len(stop) - 1
        span = f" (frames {int(start[at])}..{int(stop[at])} of one)" if at >= 0 else ""
        named = episode_files[file_of_episode[order[at]]] if at >= 0 else where
        raise DatasetError(
            f"{named}: columns dataset_from_index / dataset_to_index do not tile the {len(episode)} frames "
            f"into episodes{span}"
        )
    expected = np.repeat(columns["episode_index"][order], stop - start)
    wrong = np.flatnonzero(episode != expected)
    if len(wrong):
        frame = int(wrong[0])
        raise DatasetError(
            f"{files[file_of_row[frame]]}: column episode_index is {int(episode[frame])} at frame {frame}, "
            f"but {where} places that frame in episode {int(expected[frame])}"
        )


def _check_tasks(root: Path) -> None:
    """`meta/tasks.parquet`, which LeRobot reads, declares no more than it holds."""
    path = root / "meta" / "tasks.parquet"
    if not path.is_file():
        return
    _check_pages(path, _parquet_file(path))


def _matrix(table: pa.Table, key: str, dim: int) -> np.ndarray:
    """A checked vector column as float32 [N, dim]."""
    column = table.column(key).combine_chunks()
    # LeRobot stores a feature of shape (1,) as a plain scalar column, wider ones as lists.
    values = (column.flatten() if _is_list(column.type) else column).to_numpy(zero_copy_only=False)
    return values.astype(np.float32).reshape(len(column), dim)


def _until_first_success(episode: np.ndarray, success: np.ndarray) -> np.ndarray:
    """Mask keeping each episode's frames up to and including its first success."""
    _, inverse = np.unique(episode, return_inverse=True)
    position = np.arange(len(episode))
    first = np.full(inverse.max() + 1, len(episode))  # len(episode) = never succeeds
    np.minimum.at(first, inverse[success], position[success])
    return position <= np.where(first[inverse] < len(episode), first[inverse], -1)
