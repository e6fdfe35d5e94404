"""Fuzz the commands' inputs: mutated original demonstration files and mutated LeRobot datasets.

Every case is a valid input mutated once (seeded): an original `.pt` file given to the real
`lerobot-drail-convert --task=maze --source=<file>`, or a LeRobot dataset given to
`lerobot-drail-train` (behaviour cloning on Maze): every `--full-train-every`-th dataset case runs
the whole command (one epoch), the others its pre-flight, everything the command does before its
first epoch (`train_preflight`: the dataset is loaded and checked, its statistics computed, the
policy built), with the command's error handling. Each case runs in its own child process with
an address-space limit (RLIMIT_AS) of the child's size when it starts plus `--limit-mib` (1 GiB)
and a per-case timeout; the whole campaign is bounded by `--budget-s` (no case starts after it,
and the report says how many ran). The children are forked from server processes that imported the
commands once (a fresh interpreter per case spends seconds importing torch and LeRobot, and
parsing the training config seconds more); each child runs the command's `main`, exactly what
its console script runs. A case passes when the command

- succeeds and its output is right: the converted dataset holds exactly the file's transitions
  up to its last `done` (read back with pyarrow and compared with torch's own reading of the
  file); the training loaded every frame and episode the dataset declares (and a full run's
  final checkpoint is complete); or
- exits 2 with exactly one `error:` line on stderr and no traceback.

Anything else is a violation: a traceback or another exit status, several error lines, a timeout
(a hang), a signal (a crash), an allocation refused under the limit (more than 1 GiB), a wrong
output, or code run from a pickle. The script then exits 1, lists each, and keeps its input
under `<work>/violations/`.

    python scripts/bench/fuzz_inputs.py --cases 1000 --seed 0 --timeout-s 180 --budget-s 3600 \\
        --workers 2 --out results/fuzz_inputs/README.md

`--only pt:17` reruns one case (its mutation is drawn from the seed, the kind and the index).
"""

from __future__ import annotations

import argparse
import collections
import copy
import io
import json
import os
import pickle
import platform
import random
import resource
import shlex
import shutil
import signal
import subprocess
import sys
import threading
import time
import traceback
import zipfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
KINDS = ("pt", "dataset")
EPISODE_LENGTHS = (7, 12, 5)
OBS_DIM, ACTION_DIM = 6, 2
PASSED = ("accepted", "refused")
MEMORY_WORDS = (
    "MemoryError",
    "can't allocate memory",
    "Cannot allocate memory",
    "bad_alloc",
    "out of memory",
    "ArrowMemoryError",
    "malloc of size",
    "failed to allocate",
)
TRAIN_ARGS = [
    "--config_path=configs/maze/bc.yaml",
    "--epochs=1",
    "--eval_every_epochs=0",
    "--save_every_epochs=0",
    "--eval.n_episodes=1",
    "--eval.n_envs=1",
    "--progress=false",
    "--torch_threads=1",
]


def environment() -> dict[str, str]:
    """The server and its children run this checkout's code, offline, with few malloc arenas
    (each thread's arena would otherwise reserve 64 MiB of address space)."""
    path = os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH", "")) if p)
    return {
        **os.environ,
        "PYTHONPATH": path,
        "HF_HUB_OFFLINE": "1",
        "MUJOCO_GL": "egl",
        "MALLOC_ARENA_MAX": "2",
        "OMP_NUM_THREADS": "1",
        # jemalloc, arrow's default, keeps a background thread, and a process that forks should
        # have no other threads; glibc's malloc has none.
        "ARROW_DEFAULT_MEMORY_POOL": "system",
    }


# --- the fork server ---------------------------------------------------------------------------


def _preload() -> None:
    """Import the commands and what they import lazily, once, before any child is forked."""
    import lerobot.datasets.lerobot_dataset  # noqa: F401
    import pyarrow.parquet  # noqa: F401

    import lerobot_drail.data.original  # noqa: F401
    import lerobot_drail.runs.evaluation  # noqa: F401
    import lerobot_drail.scripts.convert  # noqa: F401
    import lerobot_drail.scripts.train  # noqa: F401
    import lerobot_drail.training.offline  # noqa: F401
    from lerobot_drail.scripts._cli import import_task_modules

    import_task_modules()
    global TRAIN_TEMPLATE
    TRAIN_TEMPLATE = _train_config([*TRAIN_ARGS, "--dataset.root=/nonexistent", "--output_dir=/nonexistent"])


TRAIN_TEMPLATE: Any = None  # the parsed TRAIN_ARGS, in the server


def _train_config(argv: list[str]) -> Any:
    """`lerobot-drail-train`'s config for `argv`, parsed as the command parses it."""
    import draccus

    from lerobot_drail.training.config import TrainConfig

    config_path = next(a.split("=", 1)[1] for a in argv if a.startswith("--config_path="))
    args = [a for a in argv if not a.startswith("--config_path=")]
    return draccus.parse(TrainConfig, config_path=str(REPO / config_path), args=args)


def train_preflight(root: Path, output: Path) -> None:
    """What `lerobot-drail-train` (`TRAIN_ARGS`, dataset `root`) does before its first epoch,
    with the command's error handling: resolve the device, build the offline loop, which loads
    and checks the dataset, computes its statistics and builds the policy; then write what it
    loaded to `output`/preflight.json. (Parsing the arguments, the same for every case and
    seconds of CPU, is done once by the server.)"""
    from lerobot.utils.random_utils import set_seed

    from lerobot_drail.scripts._cli import run_cli
    from lerobot_drail.tasks import get_task
    from lerobot_drail.training.offline import OfflineLoop
    from lerobot_drail.training.run import resolve_device

    cfg = copy.deepcopy(TRAIN_TEMPLATE)
    cfg.dataset.root, cfg.output_dir = str(root), str(output)

    def preflight() -> None:
        resolve_device(cfg)
        task = get_task(cfg.task)
        task.check_options(cfg.env_options)
        set_seed(cfg.seed)
        loop = OfflineLoop(cfg, task)
        output.mkdir(parents=True)
        loaded = {"n_transitions": len(loop.expert), "n_episodes": loop.expert.n_episodes}
        (output / "preflight.json").write_text(json.dumps(loaded))
        print(f"loaded {loaded['n_transitions']} transitions, {loaded['n_episodes']} episodes")

    run_cli(preflight)


def _vm_status() -> dict[str, int]:
    """This process's VmSize, VmPeak, VmRSS and VmHWM in bytes."""
    out = {}
    for line in Path("/proc/self/status").read_text().splitlines():
        key, _, value = line.partition(":")
        if key in ("VmSize", "VmPeak", "VmRSS", "VmHWM"):
            out[key] = int(value.split()[0]) * 1024
    return out


def _child_main(request: dict[str, Any]) -> int:
    """Run one request in this (forked) child: its command's `main`, or a verification."""
    if request["command"] == "convert":
        from lerobot_drail.scripts import convert

        convert.main(request["argv"])
    elif request["command"] == "train":
        from lerobot_drail.scripts import train

        train.main(request["argv"])
    elif request["command"] == "preflight":
        train_preflight(Path(request["argv"][0]), Path(request["argv"][1]))
    elif request["command"] == "verify_conversion":
        verify_conversion(Path(request["argv"][0]), Path(request["argv"][1]))
    else:
        raise ValueError(f"unknown command {request['command']!r}")
    return 0


def _run_forked(request: dict[str, Any]) -> dict[str, Any]:
    """Fork a child for `request` (stdout and stderr to its files, RLIMIT_AS its size plus
    `extra_bytes`), wait for it at most `timeout_s`, and say how it ended."""
    sys.stdout.flush()
    sys.stderr.flush()
    start = time.monotonic()
    pid = os.fork()
    if pid == 0:  # the child
        code = 1
        try:
            os.setpgid(0, 0)
            for fd, name in ((1, "stdout"), (2, "stderr")):
                target = os.open(request[name], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
                os.dup2(target, fd)
                os.close(target)
            os.chdir(request["cwd"])
            before = _vm_status()
            limit = before["VmSize"] + request["extra_bytes"]
            resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
            try:
                code = _child_main(request)
            except SystemExit as e:
                code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
            except BaseException:
                traceback.print_exc()
                code = 1
            after = _vm_status()
            growth = {
                "extra_vm": after["VmPeak"] - before["VmSize"],
                "extra_rss": after["VmHWM"] - before["VmRSS"],
            }
            Path(request["vm_file"]).write_text(json.dumps(growth))
        finally:
            try:
                sys.stdout.flush()
                sys.stderr.flush()
            finally:
                os._exit(code)
    timed_out = False
    while True:
        done, status, usage = os.wait4(pid, os.WNOHANG)
        if done:
            break
        if time.monotonic() - start > request["timeout_s"]:
            timed_out = True
            with_group = [lambda: os.killpg(pid, signal.SIGKILL), lambda: os.kill(pid, signal.SIGKILL)]
            for kill in with_group:
                try:
                    kill()
                    break
                except ProcessLookupError:
                    continue
            done, status, usage = os.wait4(pid, 0)
            break
        time.sleep(0.01)
    return {
        "exit": os.waitstatus_to_exitcode(status) if os.WIFEXITED(status) else None,
        "signal": os.WTERMSIG(status) if os.WIFSIGNALED(status) else None,
        "timed_out": timed_out,
        "wall_s": round(time.monotonic() - start, 2),
    }


def serve() -> None:
    """Answer JSON-line requests on stdin, one forked child each, on stdout."""
    _preload()
    if threading.active_count() != 1:
        print(f"warning: {threading.active_count()} threads before forking", file=sys.stderr)
    for line in sys.stdin:
        print(json.dumps(_run_forked(json.loads(line))), flush=True)


class Server:
    """The fork server, a child process of this one."""

    def __init__(self, log: Path):
        self.log = open(log, "w")  # noqa: SIM115
        self.proc = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), "--serve"],
            cwd=REPO,
            env=environment(),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self.log,
            text=True,
        )

    def run(self, request: dict[str, Any]) -> dict[str, Any]:
        self.proc.stdin.write(json.dumps(request) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the fork server died; see {self.log.name}")
        return json.loads(line)

    def close(self) -> None:
        self.proc.stdin.close()
        try:
            self.proc.wait(timeout=120)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.log.close()


# --- forged torch archives ---------------------------------------------------------------------

STORAGE_KINDS = {  # torch storage class -> (numpy dtype, bytes per element)
    "FloatStorage": ("float32", 4),
    "DoubleStorage": ("float64", 8),
    "HalfStorage": ("float16", 2),
    "LongStorage": ("int64", 8),
    "IntStorage": ("int32", 4),
    "ShortStorage": ("int16", 2),
    "CharStorage": ("int8", 1),
    "ByteStorage": ("uint8", 1),
    "BoolStorage": ("bool", 1),
    "BFloat16Storage": (None, 2),
    "ComplexFloatStorage": ("complex64", 8),
    "ComplexDoubleStorage": ("complex128", 16),
}


@dataclass
class Storage:
    kind: str  # a torch storage class name
    data: bytes
    numel: int  # as the pickle declares it


@dataclass
class Tensor:
    storage: str
    offset: int
    size: tuple[int, ...]
    stride: tuple[int, ...]
    requires_grad: bool = False
    rebuild: str = "torch._utils\n_rebuild_tensor_v2"


@dataclass
class Call:
    """A global called with `args` when the pickle is loaded (code a safe loader never runs)."""

    target: str  # "module\nname"
    args: tuple


@dataclass
class Archive:
    """A torch.save archive, spelled out: a dict (or list) of tensors and plain values."""

    entries: dict[Any, Any]
    storages: dict[str, Storage]
    top: str = "dict"
    prefix: str = "archive"

    def copy(self) -> Archive:
        return copy.deepcopy(self)


def archive_of(tensors: dict[str, Any], views: bool = False) -> Archive:
    """The archive torch.save would write for `tensors` (numpy arrays by key); with `views`,
    obs and next_obs are views of one [N, 2 * obs_dim] storage."""
    import numpy as np

    kinds = {np.dtype(v): k for k, (v, _) in STORAGE_KINDS.items() if v}
    entries, storages = {}, {}
    for key, value in tensors.items():
        if views and key in ("obs", "next_obs"):
            continue
        value = np.ascontiguousarray(value)
        storages[str(len(storages))] = Storage(kinds[value.dtype], value.tobytes(), value.size)
        strides = tuple(s // value.itemsize for s in value.strides)
        entries[key] = Tensor(str(len(storages) - 1), 0, value.shape, strides)
    if views:
        obs, next_obs = tensors["obs"], tensors["next_obs"]
        both = np.ascontiguousarray(np.concatenate([obs, next_obs], axis=1))
        key = str(len(storages))
        storages[key] = Storage(kinds[both.dtype], both.tobytes(), both.size)
        n, d = obs.shape
        entries["obs"] = Tensor(key, 0, (n, d), (2 * d, 1))
        entries["next_obs"] = Tensor(key, d, (n, d), (2 * d, 1))
    return Archive(entries, storages)


def _string(text: str) -> bytes:
    data = text.encode()
    return b"X" + len(data).to_bytes(4, "little") + data


def _int(n: int) -> bytes:
    if -(2**31) <= n < 2**31:
        return b"J" + n.to_bytes(4, "little", signed=True)
    encoded = pickle.encode_long(n)
    return b"\x8a" + bytes([len(encoded)]) + encoded


def _tuple(values: tuple) -> bytes:
    return b"(" + b"".join(_object(v) for v in values) + b"t"


def _object(value: Any, storages: dict[str, Storage] | None = None) -> bytes:
    if isinstance(value, Tensor):
        storage = storages.get(value.storage) if storages else None
        kind = storage.kind if storage else "FloatStorage"
        numel = storage.numel if storage else 0
        reference = b"(" + _string("storage") + b"ctorch\n" + kind.encode() + b"\n"
        reference += _string(value.storage) + _string("cpu") + _int(numel) + b"tQ"
        return (
            b"c"
            + value.rebuild.encode()
            + b"\n("
            + reference
            + _int(value.offset)
            + _tuple(value.size)
            + _tuple(value.stride)
            + (b"\x88" if value.requires_grad else b"\x89")
            + b"ccollections\nOrderedDict\n)Rt"
            + b"R"
        )
    if isinstance(value, Call):
        return b"c" + value.target.encode() + b"\n" + _tuple(value.args) + b"R"
    if isinstance(value, str):
        return _string(value)
    if type(value) is int:
        return _int(value)
    if isinstance(value, tuple):
        return b"(" + b"".join(_object(v, storages) for v in value) + b"t"
    if isinstance(value, list):
        return b"](" + b"".join(_object(v, storages) for v in value) + b"e"
    if isinstance(value, dict):
        return b"}(" + b"".join(_object(k) + _object(v, storages) for k, v in value.items()) + b"u"
    return pickle.dumps(value, protocol=2)[2:-1]


def pickle_of(archive: Archive) -> bytes:
    """The protocol-2 pickle torch.save writes for `archive` (no memo: every value spelled out)."""
    out = bytearray(b"\x80\x02" + (b"}" if archive.top == "dict" else b"]"))
    for key, value in archive.entries.items():
        if archive.top == "dict":
            out += _object(key) + _object(value, archive.storages) + b"s"
        else:
            out += _object(value, archive.storages) + b"a"
    return bytes(out + b".")


def write_archive(path: Path, archive: Archive, pickled: bytes | None = None) -> Path:
    members = {f"{archive.prefix}/data.pkl": pickle_of(archive) if pickled is None else pickled}
    members[f"{archive.prefix}/byteorder"] = b"little"
    for key, storage in archive.storages.items():
        members[f"{archive.prefix}/data/{key}"] = storage.data
    members[f"{archive.prefix}/version"] = b"3\n"
    write_zip(path, members)
    return path


def write_zip(path: Path, members: dict[str, bytes] | list[tuple[str, bytes, int]]) -> None:
    items = members.items() if isinstance(members, dict) else members
    with zipfile.ZipFile(path, "w") as z:
        for item in items:
            name, data, compression = (*item, zipfile.ZIP_STORED) if len(item) == 2 else item
            z.writestr(
                zipfile.ZipInfo(name, date_time=(2024, 1, 1, 0, 0, 0)), data, compress_type=compression
            )


def zip_members(data: bytes) -> list[tuple[str, bytes]]:
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        return [(i.filename, z.read(i)) for i in z.infolist()]


# --- the valid inputs --------------------------------------------------------------------------


def original_arrays(seed: int, dtype: str = "float32", rewards: bool = False) -> dict[str, Any]:
    """A small valid original file's arrays: three Maze episodes with success flags."""
    import numpy as np

    rng = np.random.default_rng(seed)
    n = sum(EPISODE_LENGTHS)
    ends = np.cumsum(EPISODE_LENGTHS) - 1
    done = np.zeros(n, dtype=dtype)
    done[ends] = 1.0
    found = np.zeros(n, dtype=dtype)
    found[ends[0] - 2 : ends[0] + 1] = 1.0
    found[ends[2]] = 1.0
    arrays = {
        "obs": rng.standard_normal((n, OBS_DIM)).astype(dtype),
        "next_obs": rng.standard_normal((n, OBS_DIM)).astype(dtype),
        "actions": rng.uniform(-1, 1, (n, ACTION_DIM)).astype(dtype),
        "done": done,
        "ep_dist": rng.uniform(0, 1, n).astype(dtype),
        "ep_found_goal": found,
    }
    if rewards:
        arrays["rewards"] = rng.standard_normal(n).astype(dtype)
    return arrays


@dataclass
class Bases:
    """The valid inputs every case starts from."""

    archives: list[Archive]  # forged, valid
    saved: list[bytes]  # written by torch.save
    dataset: Path  # a LeRobot dataset of the first file


def make_bases(folder: Path) -> Bases:
    import torch

    from lerobot_drail.data.original import convert_original
    from lerobot_drail.tasks import get_task

    folder.mkdir(parents=True)
    arrays = [original_arrays(0), original_arrays(1, "float64", rewards=True), original_arrays(2)]
    archives = [archive_of(arrays[0]), archive_of(arrays[1]), archive_of(arrays[2], views=True)]
    saved = []
    for i, a in enumerate(arrays):
        buffer = io.BytesIO()
        torch.save({k: torch.from_numpy(v) for k, v in a.items()}, buffer)
        saved.append(buffer.getvalue())
        if i == 2:  # views of one storage, as torch.save writes them
            both = torch.cat([torch.from_numpy(a["obs"]), torch.from_numpy(a["next_obs"])], dim=1)
            tensors = {k: torch.from_numpy(v) for k, v in a.items()}
            tensors.update(obs=both[:, :OBS_DIM], next_obs=both[:, OBS_DIM:])
            buffer = io.BytesIO()
            torch.save(tensors, buffer)
            saved.append(buffer.getvalue())
    source = write_archive(folder / "valid.pt", archives[0])
    dataset = folder / "maze_valid"
    import logging

    logging.getLogger("lerobot_drail.data.original").setLevel(logging.ERROR)
    convert_original(source, get_task("maze"), dataset, "fuzz/maze_valid")
    return Bases(archives, saved, dataset)


# --- mutations of original files ---------------------------------------------------------------


def interesting(rng: random.Random, value: int) -> int:
    """A replacement for an integer a file declares: off by one, zero, negative or huge."""
    return rng.choice(
        [0, 1, -1, value - 1, value + 1, 2 * value + 1, value * 1000, 2**31 - 1, -(2**31), 2**40, 2**62]
        + [rng.randrange(1 << 31)]
    )


def _flip(rng: random.Random, data: bytes, start: int = 0, end: int | None = None, most: int = 8) -> bytes:
    data = bytearray(data)
    end = len(data) if end is None else end
    if end <= start:
        return bytes(data)
    for _ in range(rng.randint(1, most)):
        data[rng.randrange(start, end)] ^= 1 << rng.randrange(8)
    return bytes(data)


def _rezip(data: bytes, edit: Callable[[str, bytes], bytes]) -> bytes:
    out = io.BytesIO()
    write_zip(out, [(name, edit(name, value)) for name, value in zip_members(data)])
    return out.getvalue()


def pt_truncate(rng: random.Random, bases: Bases, path: Path) -> None:
    data = rng.choice(bases.saved)
    path.write_bytes(data[: rng.randrange(len(data))])


def pt_byte_flips(rng: random.Random, bases: Bases, path: Path) -> None:
    path.write_bytes(_flip(rng, rng.choice(bases.saved)))


def pt_pickle_flips(rng: random.Random, bases: Bases, path: Path) -> None:
    """Bytes of the pickle flipped, the zip rewritten around it (so its CRC is right)."""
    path.write_bytes(
        _rezip(
            rng.choice(bases.saved), lambda n, v: _flip(rng, v, 2, most=4) if n.endswith("data.pkl") else v
        )
    )


def pt_storage_flips(rng: random.Random, bases: Bases, path: Path) -> None:
    """A storage's bytes flipped: other numbers, NaN/Inf, flags other than 0 and 1."""
    data = rng.choice(bases.saved)
    names = [n for n, _ in zip_members(data) if "/data/" in n]
    target = rng.choice(names)
    path.write_bytes(_rezip(data, lambda n, v: _flip(rng, v, most=16) if n == target else v))


def _some_tensor(rng: random.Random, archive: Archive) -> Tensor:
    return archive.entries[rng.choice([k for k, v in archive.entries.items() if isinstance(v, Tensor)])]


def pt_shapes(rng: random.Random, bases: Bases, path: Path) -> None:
    """A tensor's shape changed inside its storage: fewer rows or columns, other dimensions."""
    archive = rng.choice(bases.archives).copy()
    tensor = _some_tensor(rng, archive)
    numel = archive.storages[tensor.storage].numel
    choices = [
        ((), ()),
        ((numel,), (1,)),
        ((max(numel // 3, 1), 3), (3, 1)),
        ((1, numel), (numel, 1)),
        ((2, max(numel // 2, 1) // 2, 2), (max(numel // 2, 1), 2, 1)),
        ((0,) + tensor.size[1:], tensor.stride),
        (tuple(max(n - 1, 0) for n in tensor.size), tensor.stride),
        (tensor.size[::-1], tensor.stride[::-1]),
        ((tensor.size[0],), (tensor.stride[0],)),
    ]
    tensor.size, tensor.stride = rng.choice(choices)
    write_archive(path, archive)


def pt_dtypes(rng: random.Random, bases: Bases, path: Path) -> None:
    """A storage's element type changed, its declared element count kept or made consistent."""
    archive = rng.choice(bases.archives).copy()
    storage = archive.storages[rng.choice(list(archive.storages))]
    storage.kind = rng.choice(list(STORAGE_KINDS))
    if rng.random() < 0.5:
        storage.numel = len(storage.data) // STORAGE_KINDS[storage.kind][1]
    write_archive(path, archive)


def pt_declared_sizes(rng: random.Random, bases: Bases, path: Path) -> None:
    """Sizes declared larger or smaller than what is stored: a storage's element count in the
    pickle, or a member's sizes in the zip directory."""
    archive = rng.choice(bases.archives).copy()
    if rng.random() < 0.5:
        storage = archive.storages[rng.choice(list(archive.storages))]
        storage.numel = interesting(rng, storage.numel)
        write_archive(path, archive)
        return
    write_archive(path, archive)
    data = bytearray(path.read_bytes())
    headers = [i for i in range(len(data) - 4) if data[i : i + 4] in (b"PK\x01\x02", b"PK\x03\x04")]
    at = rng.choice(headers)
    field_at = at + (rng.choice((20, 24)) if data[at + 2] == 1 else rng.choice((18, 22)))
    value = int.from_bytes(data[field_at : field_at + 4], "little")
    data[field_at : field_at + 4] = (interesting(rng, value) % (1 << 32)).to_bytes(4, "little")
    path.write_bytes(bytes(data))


def pt_views(rng: random.Random, bases: Bases, path: Path) -> None:
    """A tensor's storage offset, sizes or strides edited: views past the storage's end,
    expanded (zero-stride) or overlapping views, negative values, huge element counts."""
    archive = rng.choice(bases.archives).copy()
    tensor = _some_tensor(rng, archive)
    numel = archive.storages[tensor.storage].numel
    edit = rng.choice(["offset", "size", "stride", "expand", "overlap", "dims", "empty"])
    if edit == "offset":
        tensor.offset = rng.choice([interesting(rng, tensor.offset), numel, numel - 1, numel + 1])
    elif edit == "size":
        i = rng.randrange(len(tensor.size))
        tensor.size = tensor.size[:i] + (interesting(rng, tensor.size[i]),) + tensor.size[i + 1 :]
    elif edit == "stride":
        i = rng.randrange(len(tensor.stride))
        tensor.stride = tensor.stride[:i] + (interesting(rng, tensor.stride[i]),) + tensor.stride[i + 1 :]
    elif edit == "expand":  # the 2.3 KB file of 24 GB: every row the same few elements
        tensor.size = (rng.choice([10**6, 10**9, 2**40]),) + tensor.size[1:]
        tensor.stride = (0,) + tensor.stride[1:]
    elif edit == "overlap":
        tensor.stride = tuple(1 for _ in tensor.stride)
        tensor.size = tuple(n * rng.randint(1, 4) for n in tensor.size)
    elif edit == "dims":
        tensor.size, tensor.stride = tensor.size + (rng.randint(1, 5),), tensor.stride + (0,)
    else:
        tensor.size = (0,) + tensor.size[1:]
        tensor.offset = interesting(rng, numel)
    write_archive(path, archive)


def pt_keys(rng: random.Random, bases: Bases, path: Path) -> None:
    """Keys dropped, renamed or added; values that are not tensors; a list instead of a dict."""
    archive = rng.choice(bases.archives).copy()
    keys = list(archive.entries)
    edit = rng.choice(["drop", "rename", "value", "extra", "list", "nested"])
    key = rng.choice(keys)
    if edit == "drop":
        del archive.entries[key]
    elif edit == "rename":
        archive.entries[key.upper() if rng.random() < 0.5 else 7] = archive.entries.pop(key)
    elif edit == "value":
        archive.entries[key] = rng.choice(["text", 3, 2.5, None, [1, 2], {"a": 1}, (1, 2), b"\x00" * 8])
    elif edit == "extra":
        archive.entries[rng.choice(["ep_x", 0, "rewards", "obs2"])] = archive.entries[rng.choice(keys)]
    elif edit == "list":
        archive.top = "list"
    else:
        archive.entries[key] = [archive.entries[key]]
        archive.top = "dict"
    write_archive(path, archive)


def pt_code(rng: random.Random, bases: Bases, path: Path) -> None:
    """A pickle that calls code when loaded (it would create `<case>/code_ran`), or rebuilds
    its tensors with another of torch's functions."""
    archive = rng.choice(bases.archives).copy()
    marker = str(path.parent / "code_ran")
    key = rng.choice(list(archive.entries))
    if rng.random() < 0.5:
        target = rng.choice(["builtins\nopen", "io\nopen", "pathlib\nPath.touch", "os\nmkdir"])
        archive.entries[key] = Call(target, (marker, "w") if "open" in target else (marker,))
    else:
        tensor = _some_tensor(rng, archive)
        tensor.rebuild = rng.choice(
            [
                "torch._utils\n_rebuild_tensor",
                "torch._utils\n_rebuild_parameter",
                "torch._utils\n_rebuild_wrapper_subclass",
                "torch._utils\n_rebuild_device_tensor_from_numpy",
                "torch._tensor\n_rebuild_from_type_v2",
                "torch\nSize",
            ]
        )
    write_archive(path, archive)


def pt_zip(rng: random.Random, bases: Bases, path: Path) -> None:
    """The zip itself: a compressed member, a duplicate, a missing or misplaced member, junk."""
    members = [(n, v, zipfile.ZIP_STORED) for n, v in zip_members(rng.choice(bases.saved))]
    edit = rng.choice(["compress", "duplicate", "drop", "prefix", "junk", "empty", "reorder"])
    i = rng.randrange(len(members))
    name, value, _ = members[i]
    if edit == "compress":
        members[i] = (name, value, zipfile.ZIP_DEFLATED)
    elif edit == "duplicate":
        members.append((name, _flip(rng, value) if value else value, zipfile.ZIP_STORED))
    elif edit == "drop":
        del members[i]
    elif edit == "prefix":
        members[i] = ("other/" + name.split("/", 1)[1], value, zipfile.ZIP_STORED)
    elif edit == "junk":
        members.insert(rng.randrange(len(members) + 1), ("archive/junk", os.urandom(64), zipfile.ZIP_STORED))
    elif edit == "empty":
        members = []
    else:
        rng.shuffle(members)
    write_zip(path, members)


PT_MUTATIONS: dict[str, Callable[[random.Random, Bases, Path], None]] = {
    "truncation": pt_truncate,
    "byte flips": pt_byte_flips,
    "pickle byte flips": pt_pickle_flips,
    "storage byte flips": pt_storage_flips,
    "shape edits": pt_shapes,
    "dtype edits": pt_dtypes,
    "declared sizes": pt_declared_sizes,
    "offset/size/stride edits": pt_views,
    "key and value edits": pt_keys,
    "code in the pickle": pt_code,
    "zip edits": pt_zip,
}


# --- Thrift compact encoding (parquet footers and page headers) --------------------------------


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        if n < 0x80:
            return bytes(out + bytes([n]))
        out.append(n & 0x7F | 0x80)
        n >>= 7


def _zigzag(n: int) -> int:
    return 2 * n if n >= 0 else -2 * n - 1


def encode_struct(fields: dict[int, tuple[int, Any]]) -> bytes:
    """The compact-protocol bytes of a struct as `parquet_pages.CompactReader.struct` reads it."""
    from lerobot_drail.data import parquet_pages as pp

    out, last = bytearray(), 0
    for fid in sorted(fields):
        ttype, value = fields[fid]
        if ttype in (pp.T_TRUE, pp.T_FALSE):
            ttype = pp.T_TRUE if value else pp.T_FALSE
        delta = fid - last
        out += bytes([delta << 4 | ttype]) if 0 < delta <= 15 else bytes([ttype]) + _varint(_zigzag(fid))
        last = fid
        if ttype not in (pp.T_TRUE, pp.T_FALSE):
            out += _encode_value(ttype, value)
    return bytes(out + b"\x00")


def _encode_value(ttype: int, value: Any) -> bytes:
    from lerobot_drail.data import parquet_pages as pp

    if ttype in (pp.T_TRUE, pp.T_FALSE):
        return bytes([1 if value else 2])
    if ttype == pp.T_BYTE:
        return bytes([value & 0xFF])
    if ttype in (pp.T_I16, pp.T_I32, pp.T_I64):
        return _varint(_zigzag(value))
    if ttype == pp.T_DOUBLE:
        return value
    if ttype == pp.T_BINARY:
        return _varint(len(value)) + value
    if ttype in (pp.T_LIST, pp.T_SET):
        elem, items = value
        header = (
            bytes([len(items) << 4 | elem]) if len(items) < 15 else bytes([0xF0 | elem]) + _varint(len(items))
        )
        return header + b"".join(_encode_value(elem, item) for item in items)
    if ttype == pp.T_MAP:
        key, val, items = value
        if not items:
            return b"\x00"
        pairs = b"".join(_encode_value(key, k) + _encode_value(val, v) for k, v in items)
        return _varint(len(items)) + bytes([key << 4 | val]) + pairs
    if ttype == pp.T_STRUCT:
        return encode_struct(value)
    raise ValueError(f"unknown type {ttype}")


def integer_paths(struct: dict, prefix: tuple = ()) -> Iterator[tuple]:
    """Paths (field ids, and list positions) to every integer in a parsed struct."""
    from lerobot_drail.data import parquet_pages as pp

    for fid, (ttype, value) in struct.items():
        if ttype in (pp.T_BYTE, pp.T_I16, pp.T_I32, pp.T_I64):
            yield (*prefix, fid)
        elif ttype == pp.T_STRUCT:
            yield from integer_paths(value, (*prefix, fid))
        elif ttype in (pp.T_LIST, pp.T_SET) and value[0] == pp.T_STRUCT:
            for i, item in enumerate(value[1]):
                yield from integer_paths(item, (*prefix, fid, i))


def _get(struct: dict, path: tuple) -> int:
    ttype, value = struct[path[0]]
    if len(path) == 1:
        return value
    if isinstance(value, dict):
        return _get(value, path[1:])
    return _get(value[1][path[1]], path[2:])


def _set(struct: dict, path: tuple, new: int) -> None:
    ttype, value = struct[path[0]]
    if len(path) == 1:
        struct[path[0]] = (ttype, new)
    elif isinstance(value, dict):
        _set(value, path[1:], new)
    else:
        _set(value[1][path[1]], path[2:], new)


def edit_footer(rng: random.Random, data: bytes) -> bytes:
    """A random integer of the parquet footer (row counts, value counts, sizes, offsets, types,
    schema) replaced by an `interesting` one; the footer re-encoded at the file's end."""

    def edit(footer: dict) -> None:
        paths = list(integer_paths(footer))
        # FileMetaData 3: num_rows; 4: row groups (RowGroup 1: columns, 2: bytes, 3: num_rows;
        # ColumnChunk 3: ColumnMetaData, whose 5..11 are value counts, sizes and page offsets).
        read = {i for i, name in enumerate(_leaf_names(footer)) if name.split(".")[0] in READ_COLUMNS}
        sizes = [p for p in paths if p == (3,) or (p[0] == 4 and len(p) == 3 and p[2] in (2, 3))]
        sizes += [
            p for p in paths if len(p) == 6 and p[0] == 4 and p[3] in read and p[4] == 3 and 5 <= p[5] <= 11
        ]
        path = rng.choice(sizes if sizes and rng.random() < 0.8 else paths)
        _set(footer, path, interesting(rng, _get(footer, path)))

    return replace_footer(data, edit)


READ_COLUMNS = ("observation", "action", "episode_index", "index", "dataset_from_index", "dataset_to_index")


def _leaf_names(footer: dict) -> list[str]:
    """The dotted path of each leaf column, from the first row group's column chunks."""
    groups = footer.get(4, (None, (None, [])))[1][1]
    if not groups:
        return []
    chunks = groups[0].get(1, (None, (None, [])))[1][1]
    names = []
    for chunk in chunks:
        parts = chunk.get(3, (None, {}))[1].get(3, (None, (None, [])))[1][1]
        names.append(".".join(p.decode(errors="replace") for p in parts))
    return names


def page_headers(data: bytes) -> list[tuple[str, Any]]:
    """(leaf column path, `parquet_pages.PageHeader`) of every page of the parquet file `data`."""
    import pyarrow.parquet as pq

    from lerobot_drail.data import parquet_pages as pp

    metadata = pq.ParquetFile(io.BytesIO(data)).metadata
    pages = []
    for group in range(metadata.num_row_groups):
        for column in range(metadata.num_columns):
            chunk = metadata.row_group(group).column(column)
            pos = chunk.data_page_offset
            if chunk.has_dictionary_page and 0 < (chunk.dictionary_page_offset or 0) < pos:
                pos = chunk.dictionary_page_offset
            end = pos + chunk.total_compressed_size
            while pos < end:
                page = pp.read_page_header(data, pos, end)
                pages.append((chunk.path_in_schema, page))
                pos += page.header_bytes + page.compressed_size
    return pages


def replace_page_header(data: bytes, page: Any, fields: dict[int, tuple[int, Any]]) -> bytes | None:
    """`data` with the header of `page` replaced by `fields`, kept at its length (its statistics
    dropped to make room, unknown fields, which readers skip, to fill it); None where it does
    not fit."""
    from lerobot_drail.data import parquet_pages as pp

    fields = copy.deepcopy(fields)
    if len(encode_struct(fields)) > page.header_bytes:
        for sub, stats in ((pp.DATA_PAGE_HEADER, 5), (pp.DATA_PAGE_HEADER_V2, 8)):
            if sub in fields:
                fields[sub][1].pop(stats, None)
    room = page.header_bytes - len(encode_struct(fields))
    if room < 0:
        return None
    first = max(*fields, pp.DATA_PAGE_HEADER_V2) + 8  # past every field a PageHeader has
    for k in range(room):  # one byte each: an unknown boolean field
        fields[first + k] = (pp.T_TRUE, True)
    header = encode_struct(fields)
    assert len(header) == page.header_bytes
    return data[: page.start] + header + data[page.start + page.header_bytes :]


def edit_page_header(rng: random.Random, data: bytes) -> bytes | None:
    """A random integer of one page header (sizes, value counts, encodings, types) replaced by
    an `interesting` one (`replace_page_header`); None where it does not fit."""
    read, others = [], []
    for column, page in page_headers(data):
        (read if column.split(".")[0] in READ_COLUMNS else others).append(page)
    page = rng.choice(read if read and rng.random() < 0.8 else others + read)
    fields = copy.deepcopy(page.fields)
    paths = list(integer_paths(fields))
    main = [p for p in paths if p in ((2,), (3,), (5, 1), (7, 1), (8, 1), (8, 3), (8, 5), (8, 6))]
    path = rng.choice(main if rng.random() < 0.8 else paths)
    _set(fields, path, interesting(rng, _get(fields, path)))
    return replace_page_header(data, page, fields)


def replace_footer(data: bytes, edit: Callable[[dict], None]) -> bytes:
    """`data` with its parquet footer parsed, changed by `edit`, and re-encoded at its end."""
    from lerobot_drail.data.parquet_pages import CompactReader

    length = int.from_bytes(data[-8:-4], "little")
    start = len(data) - 8 - length
    footer = CompactReader(data, start, len(data) - 8).struct()
    edit(footer)
    encoded = encode_struct(footer)
    return data[:start] + encoded + len(encoded).to_bytes(4, "little") + b"PAR1"


# --- mutations of datasets ---------------------------------------------------------------------


def _data_file(root: Path) -> Path:
    return sorted((root / "data").glob("*/*.parquet"))[0]


def _episodes_file(root: Path) -> Path:
    return sorted((root / "meta" / "episodes").glob("*/*.parquet"))[0]


def ds_truncate(rng: random.Random, root: Path) -> None:
    path = rng.choice([_data_file(root), _episodes_file(root), root / "meta" / "info.json"])
    data = path.read_bytes()
    path.write_bytes(data[: rng.randrange(len(data))])


def ds_byte_flips(rng: random.Random, root: Path) -> None:
    path = rng.choice([_data_file(root), _data_file(root), _episodes_file(root)])
    path.write_bytes(_flip(rng, path.read_bytes()))


def ds_page_headers(rng: random.Random, root: Path) -> None:
    path = rng.choice([_data_file(root), _data_file(root), _episodes_file(root)])
    for _ in range(20):
        edited = edit_page_header(rng, path.read_bytes())
        if edited is not None:
            path.write_bytes(edited)
            return


def ds_footer(rng: random.Random, root: Path) -> None:
    path = rng.choice([_data_file(root), _data_file(root), _episodes_file(root)])
    path.write_bytes(edit_footer(rng, path.read_bytes()))


def _rewrite(path: Path, table: Any, **options: Any) -> None:
    import pyarrow.parquet as pq

    pq.write_table(table, path, **options)


def _vector_column(values: Any, fixed: bool = True) -> Any:
    import numpy as np
    import pyarrow as pa

    values = np.asarray(values)
    flat = pa.array(values.reshape(-1))
    if fixed:
        return pa.FixedSizeListArray.from_arrays(flat, values.shape[1])
    return pa.ListArray.from_arrays(
        pa.array(np.arange(0, values.size + 1, values.shape[1], dtype=np.int32)), flat
    )


def ds_columns(rng: random.Random, root: Path) -> None:
    """A data column edited: NaN/Inf, other dtypes or list sizes, nulls, dropped or renamed
    columns, episode indices and frame indices changed, rows dropped or repeated."""
    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = _data_file(root)
    table = pq.read_table(path)
    key = rng.choice(["observation.state", "action"])
    values = np.array(table.column(key).to_pylist(), dtype=np.float32)
    i = table.schema.get_field_index(key)
    edit = rng.choice(
        ["nan", "inf", "float64", "int", "size", "variable", "ragged", "null", "drop", "rename",
         "episode", "episode shift", "index", "index gap", "index shuffle", "drop row", "repeat row",
         "string", "scalar"]
    )  # fmt: skip
    n = table.num_rows
    if edit in ("nan", "inf"):
        values[rng.randrange(n), rng.randrange(values.shape[1])] = np.nan if edit == "nan" else -np.inf
        table = table.set_column(i, key, _vector_column(values))
    elif edit == "float64":
        table = table.set_column(i, key, _vector_column(values.astype(np.float64)))
    elif edit == "int":
        table = table.set_column(i, key, _vector_column(values.astype(np.int32)))
    elif edit == "size":
        table = table.set_column(i, key, _vector_column(np.pad(values, ((0, 0), (0, 1)))))
    elif edit == "variable":  # a legitimate variant: variable-size lists of the declared size
        table = table.set_column(i, key, _vector_column(values, fixed=False))
    elif edit == "ragged":
        rows = values.tolist()
        rows[rng.randrange(n)] = rows[0][: rng.randrange(values.shape[1])]
        table = table.set_column(i, key, pa.array(rows, type=pa.list_(pa.float32())))
    elif edit == "null":
        rows = values.tolist()
        rows[rng.randrange(n)] = None
        table = table.set_column(i, key, pa.array(rows, type=pa.list_(pa.float32())))
    elif edit == "drop":
        table = table.remove_column(table.schema.get_field_index(rng.choice([key, "episode_index", "index"])))
    elif edit == "rename":
        table = table.rename_columns([c + "_x" if c == key else c for c in table.column_names])
    elif edit in ("episode", "episode shift"):
        episode = table.column("episode_index").to_numpy().copy()
        if edit == "episode":
            episode[rng.randrange(n)] = rng.choice([-1, 1, 2, 3, 99])
        else:
            episode += 1
        table = table.set_column(
            table.schema.get_field_index("episode_index"), "episode_index", pa.array(episode)
        )
    elif edit in ("index", "index gap"):
        index = table.column("index").to_numpy().copy()
        if edit == "index":
            index[rng.randrange(n)] = index[rng.randrange(n)]
        else:
            index[rng.randrange(n) :] += 1
        table = table.set_column(table.schema.get_field_index("index"), "index", pa.array(index))
    elif edit == "index shuffle":  # a legitimate variant: frames stored out of order
        table = table.take(pa.array(np.random.default_rng(rng.randrange(1 << 30)).permutation(n)))
    elif edit == "drop row":
        table = table.take(pa.array(np.delete(np.arange(n), rng.randrange(n))))
    elif edit == "repeat row":
        table = table.take(pa.array(np.insert(np.arange(n), rng.randrange(n), rng.randrange(n))))
    elif edit == "string":
        table = table.set_column(i, key, pa.array([str(r) for r in values.tolist()]))
    else:
        table = table.set_column(i, key, pa.array(values[:, 0]))
    _rewrite(path, table)


def ds_writer_options(rng: random.Random, root: Path) -> None:
    """Legitimate variants: the data written with other codecs, page versions and layouts."""
    import pyarrow.parquet as pq

    path = _data_file(root)
    table = pq.read_table(path)
    _rewrite(
        path,
        table,
        compression=rng.choice(["none", "snappy", "zstd", "gzip", "brotli", "lz4"]),
        data_page_version=rng.choice(["1.0", "2.0"]),
        use_dictionary=rng.random() < 0.5,
        row_group_size=rng.choice([None, 1, 5, 100]),
        data_page_size=rng.choice([None, 16, 1 << 20]),
        write_statistics=rng.random() < 0.5,
    )


def ds_info(rng: random.Random, root: Path) -> None:
    """meta/info.json edited: frame and episode counts, feature shapes and dtypes, missing
    features, another version, invalid JSON."""
    path = root / "meta" / "info.json"
    info = json.loads(path.read_text())
    key = rng.choice(["observation.state", "action", "episode_index", "index"])
    edit = rng.choice(
        ["frames", "episodes", "shape", "huge shape", "dtype", "drop", "version", "features", "json", "type"]
    )
    if edit == "frames":
        info["total_frames"] = interesting(rng, info["total_frames"])
    elif edit == "episodes":
        info["total_episodes"] = interesting(rng, info["total_episodes"])
    elif edit == "shape":
        info["features"][key]["shape"] = rng.choice([[3], [1], [0], [2, 3], [], ["6"], 6, None])
    elif edit == "huge shape":
        info["features"][key]["shape"] = [rng.choice([10**6, 10**9, 2**40])]
    elif edit == "dtype":
        info["features"][key]["dtype"] = rng.choice(["float64", "int64", "bool", "string", "image", None])
    elif edit == "drop":
        del info["features"][key]
    elif edit == "version":
        info["codebase_version"] = rng.choice(["v2.1", "v3.1", None])
    elif edit == "features":
        info["features"] = rng.choice([[], "x", None, {key: 1}])
    elif edit == "type":
        info[rng.choice(["total_frames", "total_episodes"])] = rng.choice(["24", 24.5, None, True, [24]])
    if edit == "json":
        path.write_text(path.read_text()[: rng.randrange(1, 200)])
    else:
        path.write_text(json.dumps(info))


def ds_episodes(rng: random.Random, root: Path) -> None:
    """meta/episodes edited: episode bounds, indices and counts that disagree with the data."""
    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = _episodes_file(root)
    table = pq.read_table(path)
    column = rng.choice(["episode_index", "dataset_from_index", "dataset_to_index", "length"])
    values = table.column(column).to_numpy().copy()
    edit = rng.choice(["value", "swap", "drop row", "float", "null", "drop column"])
    if edit == "value":
        values[rng.randrange(len(values))] += rng.choice([-2, -1, 1, 2, 10**9])
        table = table.set_column(table.schema.get_field_index(column), column, pa.array(values))
    elif edit == "swap":
        table = table.set_column(table.schema.get_field_index(column), column, pa.array(values[::-1].copy()))
    elif edit == "drop row":
        table = table.take(pa.array(np.arange(1, table.num_rows)))
    elif edit == "float":
        table = table.set_column(
            table.schema.get_field_index(column), column, pa.array(values.astype(np.float64))
        )
    elif edit == "null":
        rows = values.tolist()
        rows[0] = None
        table = table.set_column(
            table.schema.get_field_index(column), column, pa.array(rows, type=pa.int64())
        )
    else:
        table = table.remove_column(table.schema.get_field_index(column))
    _rewrite(path, table)


DATASET_MUTATIONS: dict[str, Callable[[random.Random, Path], None]] = {
    "truncation": ds_truncate,
    "byte flips": ds_byte_flips,
    "page header edits": ds_page_headers,
    "footer edits": ds_footer,
    "parquet column edits": ds_columns,
    "writer options": ds_writer_options,
    "meta/info.json edits": ds_info,
    "meta/episodes edits": ds_episodes,
}


# --- running and judging cases -----------------------------------------------------------------


def verify_conversion(source: Path, root: Path) -> None:
    """The dataset at `root` holds exactly the transitions of `source` up to its last `done`,
    read back with pyarrow and compared with torch's own reading of the file (the file passed
    the converter's checks, so loading it is bounded)."""
    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq
    import torch

    data = torch.load(source, map_location="cpu", weights_only=True)

    def rows(key: str, ndim: int) -> np.ndarray:
        t = data[key].detach()
        t = t[:, None] if ndim == 2 and t.ndim == 1 else t[:, 0] if ndim == 1 and t.ndim == 2 else t
        return t.to(torch.float64 if ndim == 1 else torch.float32).numpy()

    done = rows("done", 1) != 0
    keep = int(np.flatnonzero(done)[-1]) + 1
    table = pa.concat_tables([pq.read_table(f) for f in sorted((root / "data").glob("*/*.parquet"))])
    table = table.take(pa.array(np.argsort(table.column("index").to_numpy())))

    def column(key: str, dim: int) -> np.ndarray:
        values = table.column(key).combine_chunks()
        values = values.flatten() if pa.types.is_fixed_size_list(values.type) else values
        return values.to_numpy(zero_copy_only=False).reshape(len(table), dim)

    checks = {
        "observation.state": np.array_equal(column("observation.state", OBS_DIM), rows("obs", 2)[:keep]),
        "action": np.array_equal(column("action", ACTION_DIM), rows("actions", 2)[:keep]),
        "next.done": np.array_equal(column("next.done", 1)[:, 0], done[:keep]),
        "episodes": len(np.unique(table.column("episode_index").to_numpy())) == int(done[:keep].sum()),
    }
    if "ep_found_goal" in data:
        checks["next.success"] = np.array_equal(
            column("next.success", 1)[:, 0], rows("ep_found_goal", 1)[:keep] != 0
        )
    wrong = [k for k, ok in checks.items() if not ok]
    if wrong:
        print(f"wrong output: the dataset's {', '.join(wrong)} differ from the file's", file=sys.stderr)
        raise SystemExit(3)


def verify_training(run: Path, root: Path, full: bool) -> str | None:
    """Why the output of a successful training (`full`) or pre-flight is wrong (None when it is
    right): a full run's final checkpoint must be complete; both must have loaded every frame
    and episode the dataset declares."""
    from lerobot_drail.io.files import check_folder

    last = run / "checkpoints" / "last"
    try:
        info = json.loads((root / "meta" / "info.json").read_text())
        if full:
            check_folder(
                last, ("pretrained_model/model.safetensors", "pretrained_model/training_summary.json")
            )
            loaded = json.loads((last / "pretrained_model" / "training_summary.json").read_text())["dataset"]
        else:
            loaded = json.loads((run / "preflight.json").read_text())
    except (OSError, ValueError, KeyError) as e:
        return f"incomplete output: {e}"
    if (loaded["n_transitions"], loaded["n_episodes"]) != (info["total_frames"], info["total_episodes"]):
        return f"loaded {loaded} of the dataset's {info['total_frames']} frames, {info['total_episodes']} episodes"
    return None


@dataclass
class Outcome:
    kind: str
    index: int
    mutation: str
    outcome: str
    detail: str = ""
    wall_s: float = 0.0
    extra_vm: int | None = None
    extra_rss: int | None = None


def judge(reply: dict[str, Any], stderr: str) -> tuple[str, str]:
    """The outcome of a finished command, before its output is verified, and a detail line."""
    errors = [line for line in stderr.splitlines() if line.startswith("error:")]
    last = stderr.strip().splitlines()[-1] if stderr.strip() else ""
    if reply["timed_out"]:
        return "hang", f"killed after {reply['wall_s']} s"
    if reply["signal"] is not None:
        return "crash", f"signal {signal.Signals(reply['signal']).name}: {last[:200]}"
    if any(word in stderr for word in MEMORY_WORDS):
        return "over 1 GiB", last[:300]
    if "Traceback" in stderr:
        return "traceback", last[:300]
    if reply["exit"] == 0:
        return "accepted", ""
    if reply["exit"] == 2 and len(errors) == 1:
        return "refused", errors[0][:300]
    if reply["exit"] == 2:
        return "unclear refusal", f"{len(errors)} error lines: {' | '.join(errors)[:300]}"
    return "other exit", f"exit {reply['exit']}: {last[:300]}"


def run_case(
    server: Server, bases: Bases, kind: str, index: int, seed: int, folder: Path, opts: Any
) -> Outcome:
    """Mutate a valid input (drawn from `seed`, `kind` and `index`), run its command, judge it."""
    rng = random.Random(f"{seed}:{kind}:{index}")
    folder.mkdir(parents=True)
    request = {
        "cwd": str(REPO),
        "stdout": str(folder / "stdout.txt"),
        "stderr": str(folder / "stderr.txt"),
        "vm_file": str(folder / "vm.json"),
        "extra_bytes": opts.limit_mib << 20,
        "timeout_s": opts.timeout_s,
    }
    if kind == "pt":
        mutation = rng.choice(sorted(PT_MUTATIONS))
        source, output = folder / "source.pt", folder / "converted"
        PT_MUTATIONS[mutation](rng, bases, source)
        argv = ["--task=maze", f"--source={source}", f"--root={output}", "--repo_id=fuzz/case"]
        request.update(command="convert", argv=argv)
    else:
        mutation = rng.choice(sorted(DATASET_MUTATIONS))
        source, output = folder / "dataset", folder / "run"
        shutil.copytree(bases.dataset, source)
        DATASET_MUTATIONS[mutation](rng, source)
        if opts.full_train_every and index % opts.full_train_every == 0:
            argv = [
                *TRAIN_ARGS,
                f"--dataset.root={source}",
                f"--output_dir={output}",
                "--dataset.repo_id=fuzz/case",
            ]
            request.update(command="train", argv=argv)
        else:
            request.update(command="preflight", argv=[str(source), str(output)])
    reply = server.run(request)
    stderr = Path(request["stderr"]).read_text(errors="replace")
    outcome, detail = judge(reply, stderr)
    vm = json.loads(Path(request["vm_file"]).read_text()) if Path(request["vm_file"]).is_file() else {}
    if (folder / "code_ran").exists():
        outcome, detail = "ran code", "the pickle's call created code_ran"
    elif outcome == "accepted" and kind == "pt":
        check = {**request, "command": "verify_conversion", "argv": [str(source), str(output)]}
        check.update(
            stdout=str(folder / "verify.out"),
            stderr=str(folder / "verify.err"),
            vm_file=str(folder / "v.json"),
        )
        verified = server.run(check)
        if verified["exit"] != 0:
            outcome, detail = "wrong output", Path(check["stderr"]).read_text(errors="replace").strip()[-300:]
    elif outcome == "accepted":
        problem = verify_training(output, source, full=request["command"] == "train")
        if problem:
            outcome, detail = "wrong output", problem
    return Outcome(
        kind, index, mutation, outcome, detail, reply["wall_s"], vm.get("extra_vm"), vm.get("extra_rss")
    )


# --- the report --------------------------------------------------------------------------------


def machine() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        model = next(
            line.split(":", 1)[1].strip() for line in out.splitlines() if line.startswith("Model name")
        )
    except (OSError, subprocess.CalledProcessError, StopIteration):
        model = platform.processor() or "unknown"
    return f"{model}, {os.cpu_count()} CPUs"


def commit() -> str:
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True).stdout.strip()

    dirty = " (with uncommitted changes)" if git("status", "--porcelain", "--untracked-files=no") else ""
    return (git("rev-parse", "HEAD") or "unknown") + dirty


def report(results: list[Outcome], opts: Any, wall_s: float, planned: int) -> str:
    import numpy as np
    import pyarrow
    import torch

    outcomes = ["accepted", "refused"] + sorted({r.outcome for r in results} - set(PASSED))
    invocation = "python scripts/bench/fuzz_inputs.py " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    lines = [
        "# Fuzzing hostile inputs",
        "",
        f"`{invocation}`",
        "",
        f"- machine: {machine()}",
        f"- commit: {commit()}",
        f"- date: {datetime.now(UTC).date().isoformat()}; Python {platform.python_version()}, torch "
        f"{torch.__version__}, pyarrow {pyarrow.__version__}, numpy {np.__version__}",
        f"- limits per case: {opts.limit_mib} MiB of address space beyond the child's size when it starts "
        f"(RLIMIT_AS), {opts.timeout_s} s; {wall_s / 60:.1f} min in all (budget {opts.budget_s / 60:.0f} min: "
        + (
            f"all {planned} cases ran)"
            if len(results) == planned
            else f"{len(results)} of {planned} cases ran)"
        ),
        "",
        "Each case mutates a valid input once (seed "
        f"{opts.seed}): a `.pt` original file given to `lerobot-drail-convert --task=maze --source=...`, "
        "or a LeRobot dataset given to `lerobot-drail-train` (BC on Maze: every "
        f"{opts.full_train_every}th dataset case the whole command for one epoch, the others its pre-flight, "
        "everything it does before its first epoch). *accepted*: the command succeeded and its output is "
        "right (the converted dataset holds exactly the file's transitions up to its last `done`; the "
        "training loaded every frame and episode the dataset declares). *refused*: exit 2 with exactly "
        "one `error:` line and no traceback. Anything else is a violation.",
        "",
        "| input | cases | " + " | ".join(outcomes) + " |",
        "|---|---:|" + "---:|" * len(outcomes),
    ]
    for kind in KINDS:
        mine = [r for r in results if r.kind == kind]
        if mine:
            counts = collections.Counter(r.outcome for r in mine)
            lines.append(f"| {kind} | {len(mine)} | " + " | ".join(str(counts[o]) for o in outcomes) + " |")
    for kind in KINDS:
        mine = [r for r in results if r.kind == kind]
        if not mine:
            continue
        lines += ["", f"### {'original files (`.pt`)' if kind == 'pt' else 'datasets'} by mutation", ""]
        lines += [
            "| mutation | cases | " + " | ".join(outcomes) + " |",
            "|---|---:|" + "---:|" * len(outcomes),
        ]
        for mutation in sorted({r.mutation for r in mine}):
            counts = collections.Counter(r.outcome for r in mine if r.mutation == mutation)
            total = sum(counts.values())
            lines.append(f"| {mutation} | {total} | " + " | ".join(str(counts[o]) for o in outcomes) + " |")
    vms = [r.extra_vm for r in results if r.extra_vm is not None]
    rss = [r.extra_rss for r in results if r.extra_rss is not None]
    if vms:
        lines += [
            "",
            f"Largest growth of a child beyond its size at the fork: {max(vms) / 2**20:.0f} MiB of address space, "
            f"{max(rss) / 2**20:.0f} MiB resident. Slowest case: {max(r.wall_s for r in results):.1f} s.",
        ]
    refusals = collections.Counter(_refusal_class(r.detail) for r in results if r.outcome == "refused")
    lines += ["", "Most frequent refusals (paths and numbers elided):", ""]
    lines += [f"- {n} × {what}" for what, n in refusals.most_common(12)]
    violations = [r for r in results if r.outcome not in PASSED]
    lines += ["", f"**Violations: {len(violations)}.**"]
    lines += [f"- {r.kind}:{r.index} ({r.mutation}): {r.outcome}: {r.detail}" for r in violations]
    return "\n".join(lines).rstrip() + "\n"


def _refusal_class(detail: str) -> str:
    """A refusal's message without its paths and numbers, to count refusals by kind."""
    import re

    text = re.sub(r"/\S+", "<path>", detail.removeprefix("error: "))
    text = re.sub(r"-?\d+(\.\d+)?", "N", text)
    return text[:110]


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--cases", type=int, default=1000, help="cases of each kind")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timeout-s", type=float, default=180.0, help="per case")
    parser.add_argument("--budget-s", type=float, default=3600.0, help="for all cases: none starts after it")
    parser.add_argument("--limit-mib", type=int, default=1024, help="address space a case may add")
    parser.add_argument("--kinds", default=",".join(KINDS), help="pt, dataset or both")
    parser.add_argument("--only", default=None, help="one case, KIND:INDEX (kept in the work folder)")
    parser.add_argument("--work", default="outputs/fuzz_inputs", help="scratch folder (replaced)")
    parser.add_argument("--out", default=None, help="markdown report (e.g. results/fuzz_inputs/README.md)")
    parser.add_argument("--progress-every", type=int, default=50, help="cases between progress lines")
    parser.add_argument("--workers", type=int, default=1, help="fork servers running cases side by side")
    parser.add_argument(
        "--full-train-every",
        type=int,
        default=50,
        help="every Nth dataset case runs the whole lerobot-drail-train command, the others its pre-flight",
    )
    parser.add_argument("--serve", action="store_true", help=argparse.SUPPRESS)
    opts = parser.parse_args()
    if opts.serve:
        serve()
        return 0
    work = (REPO / opts.work).resolve()
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    # The servers import the commands (minutes on a busy machine) while the valid inputs are made.
    servers = [Server(work / f"server{i}.log") for i in range(opts.workers)]
    bases = make_bases(work / "base")
    if opts.only:
        kind, index = opts.only.split(":")
        plan = [(kind, int(index))]
    else:
        # The kinds alternate, so that a campaign cut short by the budget has as many of each.
        plan = [(kind, i) for i in range(opts.cases) for kind in opts.kinds.split(",")]
    pending = collections.deque(plan)
    results: list[Outcome] = []
    lock = threading.Lock()
    start = time.monotonic()

    def work_through(server: Server) -> None:
        while True:
            with lock:
                if not pending or time.monotonic() - start > opts.budget_s:
                    return
                kind, index = pending.popleft()
            folder = work / kind / f"{index:05d}"
            result = run_case(server, bases, kind, index, opts.seed, folder, opts)
            if result.outcome not in PASSED:
                shutil.copytree(folder, work / "violations" / f"{kind}-{index:05d}", symlinks=True)
            if not opts.only:
                shutil.rmtree(folder, ignore_errors=True)
            with lock:
                results.append(result)
                if result.outcome not in PASSED:
                    print(f"VIOLATION {kind}:{index} ({result.mutation}): {result.outcome}: {result.detail}")
                if len(results) % opts.progress_every == 0 or len(results) == len(plan):
                    counts = dict(collections.Counter(r.outcome for r in results))
                    print(
                        f"{len(results)}/{len(plan)} cases, {time.monotonic() - start:.0f} s: {counts}",
                        flush=True,
                    )

    threads = [threading.Thread(target=work_through, args=(server,)) for server in servers]
    try:
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    finally:
        for server in servers:
            server.close()
    results.sort(key=lambda r: (KINDS.index(r.kind), r.index))
    text = report(results, opts, time.monotonic() - start, len(plan))
    print(text)
    if opts.out:
        Path(opts.out).parent.mkdir(parents=True, exist_ok=True)
        Path(opts.out).write_text(text)
    if len(results) < len(plan):
        print(
            f"the {opts.budget_s:.0f} s budget ran out after {len(results)} of {len(plan)} cases",
            file=sys.stderr,
        )
    return 1 if any(r.outcome not in PASSED for r in results) or len(results) < len(plan) else 0


if __name__ == "__main__":
    sys.exit(main())
