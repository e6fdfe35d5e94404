"""Read the paper's original demonstration files (`torch.save` dicts) and convert them.

Format (one file per task and data level, e.g. `maze2d_100.pt`): a dict of tensors

- `obs` [N, obs_dim] and `next_obs` [N, obs_dim]: raw observations before / after each action,
- `actions` [N, action_dim],
- `done` [N]: 1.0 on the last transition of each episode,
- optional per-step `ep_*` keys; `ep_found_goal` (1.0 once the goal is reached) becomes
  `next.success`. Without it `next.success` is false everywhere (the card says so).

float32 and float64 files are accepted; the dataset stores float32. Files are opened with
torch's weights-only loader only, so a file whose pickle would run code is rejected, never run.
Before torch reads anything, the file is checked against the bytes it holds
(`check_archive_bounds`): its zip directory, then every tensor its pickle would rebuild, so
that nothing loaded or computed from it can take more memory than the file's own bytes.
Transitions after the last `done` (an episode cut off by a size limit) are dropped with a
warning. `next_obs` is validated but not stored: the dataset keeps the observation before
each action, like a recorded one. An optional `rewards` [N] key fills `next.reward` (zeros
otherwise).
"""

from __future__ import annotations

import collections
import hashlib
import io
import logging
import math
import pickle
import zipfile
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib.metadata import version
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from lerobot.datasets.dataset_metadata import CODEBASE_VERSION

from lerobot_drail.data.cards import fill_card, task_card_values
from lerobot_drail.data.writer import Episode, write_episodes_dataset
from lerobot_drail.io.files import one_line
from lerobot_drail.io.package_files import cards_dir

if TYPE_CHECKING:
    from lerobot_drail.tasks.registry import TaskSpec

logger = logging.getLogger(__name__)

REQUIRED_KEYS = ("obs", "next_obs", "actions", "done")
SUCCESS_KEY = "ep_found_goal"
REWARD_KEY = "rewards"
CARD_TEMPLATE = "converted.md"


class OriginalFileError(ValueError):
    """A demonstration file is unreadable, unsafe, malformed or does not match the task."""


@dataclass
class OriginalDemonstrations:
    """The validated content of one original file (float32 numpy arrays, trailing part dropped)."""

    path: Path
    sha256: str
    source_dtype: str  # dtype of `obs` in the file
    obs: np.ndarray  # [N, obs_dim]
    actions: np.ndarray  # [N, action_dim]
    done: np.ndarray  # [N] bool, true on each episode's last transition
    success: np.ndarray  # [N] bool (false everywhere without ep_found_goal)
    rewards: np.ndarray  # [N] float32 (zeros without a `rewards` key)
    has_success: bool
    has_rewards: bool
    n_in_file: int  # transitions in the file
    n_dropped: int  # transitions after the last `done`, not kept
    extra_keys: tuple[str, ...]  # other `ep_*` keys present (not stored)

    def __len__(self) -> int:
        return len(self.actions)

    def episodes(self) -> list[Episode]:
        ends = np.flatnonzero(self.done) + 1
        starts = np.concatenate([[0], ends[:-1]])
        return [
            Episode(
                obs=self.obs[a:b],
                actions=self.actions[a:b],
                rewards=self.rewards[a:b],
                success=self.success[a:b],
            )
            for a, b in zip(starts, ends, strict=True)
        ]


def sha256_of(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _load_weights_only(path: Path) -> Any:
    if not path.exists():
        raise FileNotFoundError(f"demonstration file {path} does not exist")
    if not path.is_file():
        raise OriginalFileError(f"demonstration file {path} is not a file")
    if path.stat().st_size == 0:
        raise OriginalFileError(f"demonstration file {path} is empty")
    # torch.save has written zip archives since torch 1.6; anything else is not such a file.
    try:
        is_zip = zipfile.is_zipfile(path)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError):  # e.g. a "multi-disk" end record
        is_zip = False
    if not is_zip:
        raise OriginalFileError(f"{path} is not a torch archive (torch.save's zip format)")
    check_archive_bounds(path)
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except MemoryError:  # the checks above make this a bug, not a bad file: never hide it
        raise
    except Exception as e:
        first = " ".join(str(e).split())
        if "Weights only load failed" in first:
            raise OriginalFileError(
                f"refusing {path}: its pickle needs arbitrary code (rejected by torch's weights-only "
                "loader); only plain tensors in a dict are accepted"
            ) from None
        raise OriginalFileError(f"{path} is not a readable torch archive: {first[:200]}") from None


def check_archive_bounds(path: Path) -> None:
    """Bound what loading `path` may allocate by the bytes it holds; nothing is loaded.

    First the zip directory: torch.save writes every member uncompressed, and torch allocates
    each storage at the size its member declares, so a compressed member, a member whose
    declared size is not the bytes it holds, duplicate member names, or members declaring more
    bytes than the file has are refused. Then the pickle, read by `_TensorRecords` (which
    builds nothing: it records each storage reference and tensor rebuild and refuses any other
    object): every storage must be the member it names, of exactly `numel * itemsize` bytes,
    and every tensor, with its storage offset, sizes and strides, must lie inside its storage
    (`_check_tensor_record`). Expanded tensors (zero strides) and overlapping views are bounded
    too: no tensor has more elements than its storage holds. So whatever is computed from the
    loaded tensors is bounded by the file's size."""
    members, prefix = _archive_members(path)
    pickle_name = f"{prefix}data.pkl"
    if pickle_name not in members:
        raise OriginalFileError(f"{path} is not a readable torch archive: it has no {pickle_name}")
    try:
        with zipfile.ZipFile(path) as archive:
            pickled = archive.read(pickle_name)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, NotImplementedError) as e:
        raise OriginalFileError(f"{path} is not a readable torch archive: {one_line(e)[:200]}") from None
    records = _TensorRecords(path, pickled)
    try:
        records.load()
    except (OriginalFileError, MemoryError):
        raise
    except Exception as e:  # a malformed pickle: truncated, bad opcodes, bad arguments
        raise OriginalFileError(
            f"{path} is not a readable torch archive: its pickle is malformed ({one_line(e)[:200]})"
        ) from None
    for storage in records.storages.values():
        member = members.get(f"{prefix}data/{storage.key}")
        if member is None:
            raise OriginalFileError(
                f"refusing {path}: its pickle names storage {storage.key!r}, which it does not hold"
            )
        if member.file_size != storage.numel * storage.itemsize:
            raise OriginalFileError(
                f"refusing {path}: storage {storage.key!r} declares {storage.numel} elements of "
                f"{storage.itemsize} bytes but its member holds {member.file_size} bytes"
            )
    for tensor in records.tensors:
        _check_tensor_record(path, tensor)


def _archive_members(path: Path) -> tuple[dict[str, zipfile.ZipInfo], str]:
    """The zip members of `path` by name, and the archive's folder prefix (`<name>/`), checked
    against the file's size (see `check_archive_bounds`)."""
    try:
        with zipfile.ZipFile(path) as archive:
            infos = archive.infolist()
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as e:
        raise OriginalFileError(f"{path} is not a readable torch archive: {e}") from None
    size = path.stat().st_size
    members: dict[str, zipfile.ZipInfo] = {}
    for member in infos:
        if member.compress_type != zipfile.ZIP_STORED or member.file_size != member.compress_size:
            raise OriginalFileError(
                f"refusing {path}: its member {member.filename} declares {member.file_size} bytes from "
                f"{member.compress_size} stored (compressed); torch.save writes uncompressed archives"
            )
        if member.filename in members:
            raise OriginalFileError(f"refusing {path}: it holds two members named {member.filename}")
        members[member.filename] = member
    declared = sum(member.file_size for member in infos)
    if declared > size:
        raise OriginalFileError(
            f"refusing {path}: its members declare {declared} bytes but the file has {size}"
        )
    if not infos or "/" not in infos[0].filename:
        raise OriginalFileError(f"{path} is not a readable torch archive: its members are not in one folder")
    return members, infos[0].filename.split("/", 1)[0] + "/"


# torch's legacy storage classes that hold plain numbers, with the bytes of one element.
_STORAGE_ITEMSIZE = {
    name: torch.serialization.StorageType(name).dtype.itemsize
    for name in (
        "DoubleStorage",
        "FloatStorage",
        "HalfStorage",
        "BFloat16Storage",
        "LongStorage",
        "IntStorage",
        "ShortStorage",
        "CharStorage",
        "ByteStorage",
        "BoolStorage",
        "ComplexFloatStorage",
        "ComplexDoubleStorage",
    )
}


@dataclass(frozen=True, slots=True)
class _StorageRecord:
    """A storage the pickle references: its member key and declared element count."""

    key: str
    itemsize: int
    numel: int


@dataclass(frozen=True, slots=True)
class _TensorRecord:
    """A tensor the pickle rebuilds: a view of `storage` (offset, sizes, strides in elements)."""

    storage: _StorageRecord
    offset: int
    size: tuple[int, ...]
    stride: tuple[int, ...]


class _StorageType:
    def __init__(self, name: str):
        self.name, self.itemsize = name, _STORAGE_ITEMSIZE[name]


class _TensorRecords(pickle._Unpickler):
    """Reads a torch.save pickle without building anything: each storage reference becomes a
    `_StorageRecord` and each tensor rebuild a `_TensorRecord`; any other global is refused
    (nothing is imported). The pure-Python unpickler keeps its memo in a dict, so a hostile
    memo index cannot make it allocate. Storages are cached by key as torch caches them (the
    first reference of a key decides its size)."""

    def __init__(self, path: Path, pickled: bytes):
        super().__init__(io.BytesIO(pickled))
        self.path = path
        self.storages: dict[str, _StorageRecord] = {}
        self.tensors: list[_TensorRecord] = []

    def _refuse_opcode(self) -> None:
        raise OriginalFileError(
            f"refusing {self.path}: its pickle uses protocol-5 buffers (BYTEARRAY8, NEXT_BUFFER or "
            "READONLY_BUFFER), which torch.save never writes"
        )

    # BYTEARRAY8 allocates the length it declares before reading it; the out-of-band buffers
    # need buffers this reader does not have. A dict of tensors uses none of them.
    dispatch = {
        **pickle._Unpickler.dispatch,
        pickle.BYTEARRAY8[0]: _refuse_opcode,
        pickle.NEXT_BUFFER[0]: _refuse_opcode,
        pickle.READONLY_BUFFER[0]: _refuse_opcode,
    }

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) == ("torch._utils", "_rebuild_tensor_v2"):
            return self._rebuild_tensor
        if (module, name) == ("torch._utils", "_rebuild_parameter"):
            return lambda data, *args: data
        if (module, name) == ("collections", "OrderedDict"):
            return collections.OrderedDict
        if module == "torch" and name in _STORAGE_ITEMSIZE:
            return _StorageType(name)
        raise OriginalFileError(
            f"refusing {self.path}: its pickle needs arbitrary code ({module}.{name}); only plain tensors "
            "in a dict are accepted (checked before torch's weights-only loader reads it)"
        )

    def persistent_load(self, pid: Any) -> _StorageRecord:
        if not (isinstance(pid, tuple) and len(pid) == 5 and pid[0] in ("storage", b"storage")):
            raise OriginalFileError(f"refusing {self.path}: its pickle references {pid!r:.80}, not a storage")
        _, kind, key, _location, numel = pid
        if not isinstance(kind, _StorageType) or not isinstance(key, str) or not _is_index(numel):
            raise OriginalFileError(
                f"refusing {self.path}: its pickle references a malformed storage {pid!r:.120}"
            )
        if key not in self.storages:
            self.storages[key] = _StorageRecord(key, kind.itemsize, numel)
        return self.storages[key]

    def _rebuild_tensor(self, storage: Any, offset: Any, size: Any, stride: Any, *args: Any) -> _TensorRecord:
        if not isinstance(storage, _StorageRecord) or not (
            _is_index(offset)
            and _is_index_tuple(size)
            and _is_index_tuple(stride)
            and len(size) == len(stride)
        ):
            raise OriginalFileError(
                f"refusing {self.path}: a tensor's rebuild record is malformed (storage offset "
                f"{offset!r:.40}, size {size!r:.60}, stride {stride!r:.60}): expected non-negative integers"
            )
        tensor = _TensorRecord(storage, offset, tuple(size), tuple(stride))
        self.tensors.append(tensor)
        return tensor


def _is_index(value: Any) -> bool:
    return type(value) is int and value >= 0


def _is_index_tuple(value: Any) -> bool:
    return isinstance(value, tuple) and all(_is_index(v) for v in value)


def _check_tensor_record(path: Path, tensor: _TensorRecord) -> None:
    """A tensor lies inside its storage: every element it addresses, `offset + sum((size - 1)
    * stride)` at most, is one the storage holds, and it has no more elements than the storage
    (which bounds expanded, zero-stride, and overlapping views)."""
    storage, numel = tensor.storage, math.prod(tensor.size)
    where = (
        f"a tensor of size {tensor.size} and stride {tensor.stride} at offset {tensor.offset} of storage "
        f"{storage.key!r} ({storage.numel} elements)"
    )
    if numel == 0:
        if tensor.offset > storage.numel:
            raise OriginalFileError(f"refusing {path}: {where} starts past the storage's end")
        return
    last = tensor.offset + sum((n - 1) * s for n, s in zip(tensor.size, tensor.stride, strict=True))
    if last >= storage.numel:
        raise OriginalFileError(f"refusing {path}: {where} reaches element {last}, past the storage's end")
    if numel > storage.numel:
        raise OriginalFileError(
            f"refusing {path}: {where} has {numel} elements, more than its storage holds (an expanded or "
            "overlapping view)"
        )


def _tensor(path: Path, data: dict, key: str, ndim: int) -> torch.Tensor:
    value = data[key]
    if not isinstance(value, torch.Tensor):
        raise OriginalFileError(f"{path}: {key!r} is a {type(value).__name__}, expected a tensor")
    value = value.detach()  # a saved requires_grad flag means nothing here
    if value.ndim == 0:
        raise OriginalFileError(f"{path}: {key!r} is a scalar, expected {ndim} dimension(s)")
    if ndim == 1 and value.ndim == 2 and value.shape[1] == 1:
        value = value[:, 0]
    elif ndim == 2 and value.ndim == 1:  # [N] for a one-dimensional quantity (e.g. Sine)
        value = value[:, None]
    if value.ndim != ndim:
        raise OriginalFileError(
            f"{path}: {key!r} has shape {tuple(value.shape)}, expected {ndim} dimension(s)"
        )
    if value.is_complex() or not (value.is_floating_point() or value.dtype in _INTEGER_DTYPES):
        raise OriginalFileError(f"{path}: {key!r} has dtype {value.dtype}, expected float32 or float64")
    if value.is_floating_point() and not torch.isfinite(value).all():
        bad = (~torch.isfinite(value.reshape(len(value), -1))).any(dim=1)
        raise OriginalFileError(
            f"{path}: {key!r} has NaN/Inf values ({int(bad.sum())} transitions, first at index "
            f"{int(bad.nonzero()[0, 0])})"
        )
    return value


_INTEGER_DTYPES = (torch.bool, torch.uint8, torch.int8, torch.int16, torch.int32, torch.int64)


def _flags(path: Path, data: dict, key: str) -> np.ndarray:
    values = _tensor(path, data, key, ndim=1).to(torch.float64).numpy()
    if not np.isin(values, (0.0, 1.0)).all():
        raise OriginalFileError(f"{path}: {key!r} must hold only 0 and 1")
    return values.astype(bool)


def read_original(path: str | Path, task: TaskSpec) -> OriginalDemonstrations:
    """Load and validate an original demonstration file for `task`. Raises `OriginalFileError`
    (or `FileNotFoundError`) with a one-line message naming the problem."""
    path = Path(path).expanduser()
    data = _load_weights_only(path)
    if not isinstance(data, dict):
        raise OriginalFileError(f"{path} holds a {type(data).__name__}, expected a dict of tensors")
    missing = [k for k in REQUIRED_KEYS if k not in data]
    if missing:
        raise OriginalFileError(
            f"{path} lacks the key(s) {', '.join(missing)} (has: {', '.join(map(str, data)) or 'none'})"
        )
    for key in (*REQUIRED_KEYS, SUCCESS_KEY, REWARD_KEY):
        if key in data and not isinstance(data[key], torch.Tensor):
            raise OriginalFileError(f"{path}: {key!r} is a {type(data[key]).__name__}, expected a tensor")
    obs = _tensor(path, data, "obs", ndim=2)
    next_obs = _tensor(path, data, "next_obs", ndim=2)
    actions = _tensor(path, data, "actions", ndim=2)
    for key, value in (("obs", obs), ("next_obs", next_obs), ("actions", actions)):
        if not value.is_floating_point():
            raise OriginalFileError(f"{path}: {key!r} has dtype {value.dtype}, expected float32 or float64")
    n = len(obs)
    if n == 0:
        raise OriginalFileError(f"{path} holds no transitions (obs has 0 rows)")
    optional = [k for k in (SUCCESS_KEY, REWARD_KEY) if k in data]
    shaped = {"obs": obs, "next_obs": next_obs, "actions": actions}
    shaped |= {k: _tensor(path, data, k, ndim=1) for k in ("done", *optional)}
    lengths = {k: len(shaped[k]) for k in (*REQUIRED_KEYS, *optional)}
    if len(set(lengths.values())) != 1:
        raise OriginalFileError(
            f"{path}: length mismatch between keys ({', '.join(f'{k} {v}' for k, v in lengths.items())})"
        )
    for key, value, expected, what in (
        ("obs", obs, task.obs_dim, "obs_dim"),
        ("next_obs", next_obs, task.obs_dim, "obs_dim"),
        ("actions", actions, task.action_dim, "action_dim"),
    ):
        if value.shape[1] != expected:
            raise OriginalFileError(
                f"{path}: {key!r} has dim {value.shape[1]} but task {task.name} has {what} {expected}"
            )
    done = _flags(path, data, "done")
    if not done.any():
        raise OriginalFileError(f"{path}: 'done' is never 1, so the file has no episode boundary")
    has_success = SUCCESS_KEY in data
    success = _flags(path, data, SUCCESS_KEY) if has_success else np.zeros(n, dtype=bool)
    has_rewards = REWARD_KEY in data
    rewards = (
        _tensor(path, data, REWARD_KEY, ndim=1).to(torch.float32).numpy()
        if has_rewards
        else np.zeros(n, dtype=np.float32)
    )

    keep = int(np.flatnonzero(done)[-1]) + 1
    if keep < n:
        logger.warning(
            "%s: dropping the %d transition(s) after the last done (an unfinished episode)", path, n - keep
        )
    extra = tuple(sorted(str(k) for k in data if str(k).startswith("ep_") and k != SUCCESS_KEY))
    return OriginalDemonstrations(
        path=path,
        sha256=sha256_of(path),
        source_dtype=str(obs.dtype).removeprefix("torch."),
        obs=obs[:keep].to(torch.float32).numpy(),
        actions=actions[:keep].to(torch.float32).numpy(),
        done=done[:keep],
        success=success[:keep],
        rewards=rewards[:keep],
        has_success=has_success,
        has_rewards=has_rewards,
        n_in_file=n,
        n_dropped=n - keep,
        extra_keys=extra,
    )


def convert_original(
    path: str | Path, task: TaskSpec, root: Path, repo_id: str, overwrite: bool = False
) -> OriginalDemonstrations:
    """Convert an original file into a LeRobotDataset at `root` (same schema and writer as a
    recorded dataset, card `datasets_cards/converted.md`). Everything is validated before
    anything is written."""
    demos = read_original(path, task)
    episodes = demos.episodes()
    template_path = cards_dir() / CARD_TEMPLATE
    if not template_path.is_file():
        raise FileNotFoundError(f"dataset card template {template_path} is missing")
    lengths = [len(ep) for ep in episodes]
    n_success = sum(bool(ep.success.any()) for ep in episodes)
    values = {
        **task_card_values(task, repo_id),
        "source_name": demos.path.name,
        "source_sha256": demos.sha256,
        "source_dtype": demos.source_dtype,
        "n_in_file": demos.n_in_file,
        "dropped": (
            f"{demos.n_dropped} transition(s) after the file's last `done` (an unfinished episode)"
            if demos.n_dropped
            else "nothing (the file ends with `done`)"
        ),
        "n_episodes": len(episodes),
        "n_frames": len(demos),
        "mean_episode_length": f"{np.mean(lengths):.1f}",
        "min_episode_length": min(lengths),
        "max_episode_length": max(lengths),
        "success_source": (
            f"`{SUCCESS_KEY}` of the file ({n_success} of {len(episodes)} episodes reach it)"
            if demos.has_success
            else f"the file has no `{SUCCESS_KEY}` key, so `next.success` is false on every frame "
            "(load with `trim_at_success=False`)"
        ),
        "reward_source": (
            f"`{REWARD_KEY}` of the file" if demos.has_rewards else "not in the file: 0 on every frame"
        ),
        "extra_keys": ", ".join(f"`{k}`" for k in demos.extra_keys) or "none",
        "command": f"lerobot-drail-convert --task={task.name} --source={demos.path.name} --repo_id={repo_id}",
        "lerobot_version": version("lerobot"),
        "codebase_version": CODEBASE_VERSION,
        "date": datetime.now(UTC).date().isoformat(),
    }
    card = fill_card(template_path.read_text(), values, task)
    write_episodes_dataset(task, root, repo_id, episodes, card, overwrite=overwrite)
    return demos
