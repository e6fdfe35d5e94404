"""Where a run came from: the package's source commit, the library versions, the machine and the
expert dataset's fingerprint, one record (a segment) per stretch of training between a start or
resume and the next interruption. The trainer writes them as `provenance.json` into every
checkpoint (see docs/run-folder.md); training never reads them.

Standard library only at import: `scripts/bench/bench_report.py` loads this file by its path
(next to any version of the package) for `cpu_model`.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import socket
import subprocess
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

FORMAT = 1
# The distributions whose versions every segment records (besides this package and Python).
VERSIONED = ("lerobot", "torch", "mujoco", "gymnasium", "numpy")
GIT_TIMEOUT_S = 10
UNKNOWN = "unknown"


def cpu_model() -> str:
    """The CPU's model name (from /proc/cpuinfo where there is one)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine(device: str = "cpu") -> dict[str, Any]:
    """The host, its CPU and, for a run on a CUDA `device`, the GPU's name."""
    gpu = None
    if device.startswith("cuda"):
        import torch

        gpu = torch.cuda.get_device_name(torch.device(device))
    return {
        "host": socket.gethostname(),
        "cpu": cpu_model(),
        "cpu_cores": os.cpu_count(),
        "system": platform.platform(),
        "device": device,
        "gpu": gpu,
    }


def _git(folder: Path, *args: str) -> str | None:
    """`git -C folder args...`'s output, None where git is missing or fails. A read only: with
    `--no-optional-locks`, `git status` does not refresh the checkout's index (which would take
    `.git/index.lock`, and leave it behind if the run is killed or out of space meanwhile)."""
    try:
        done = subprocess.run(
            ["git", "--no-optional-locks", "-C", str(folder), *args],
            capture_output=True,
            text=True,
            timeout=GIT_TIMEOUT_S,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout if done.returncode == 0 else None


def source_revision(package_dir: Path | None = None) -> dict[str, Any]:
    """The git commit of the package's source and whether its checkout's tracked files differ
    from it (`dirty`); both None where the package is not a tracked part of a git checkout (an
    installed wheel) or git is unavailable."""
    package_dir = package_dir or Path(__file__).resolve().parents[1]  # lerobot_drail/
    commit = None
    if _git(package_dir, "ls-files", "--error-unmatch", "__init__.py") is not None:
        commit = _git(package_dir, "rev-parse", "HEAD")
    if commit is None:
        return {"commit": None, "dirty": None}
    status = _git(package_dir, "status", "--porcelain", "--untracked-files=no")
    return {"commit": commit.strip(), "dirty": None if status is None else bool(status.strip())}


def versions() -> dict[str, str | None]:
    """The versions of this package, Python and the `VERSIONED` distributions (None: not installed)."""
    import lerobot_drail

    found: dict[str, str | None] = {"lerobot_drail": lerobot_drail.__version__}
    for name in VERSIONED:
        try:
            found[name] = version(name)
        except PackageNotFoundError:
            found[name] = None
    found["python"] = platform.python_version()
    return found


def dataset_files(root: Path) -> list[Path]:
    """The files behind a dataset's content hash: `meta/info.json` and the data parquet files."""
    info = root / "meta" / "info.json"
    return ([info] if info.is_file() else []) + sorted((root / "data").glob("*/*.parquet"))


def content_hash(root: Path) -> str:
    """SHA-256 over `dataset_files(root)` in order: each file's path relative to `root` and the
    SHA-256 of its bytes (read in chunks, so memory stays small for large datasets)."""
    digest = hashlib.sha256()
    for path in dataset_files(root):
        with open(path, "rb") as f:
            file_digest = hashlib.file_digest(f, "sha256").hexdigest()
        digest.update(f"{path.relative_to(root).as_posix()}\0{file_digest}\n".encode())
    return digest.hexdigest()


def dataset_fingerprint(root: Path, repo_id: str | None) -> dict[str, Any]:
    """The expert dataset at `root`: repo id, folder, total episodes and frames (its
    `meta/info.json`), `content_hash` and the options it was recorded with (the command on its
    card, `lerobot_drail.data.cards.card_command`; None for a dataset without one)."""
    from lerobot_drail.data.cards import card_command, command_options

    root = Path(root).resolve()
    try:
        info = json.loads((root / "meta" / "info.json").read_text())
    except (OSError, ValueError):
        info = {}
    command = card_command(root)
    return {
        "repo_id": repo_id,
        "root": str(root),
        "n_episodes": info.get("total_episodes"),
        "n_frames": info.get("total_frames"),
        "sha256": content_hash(root),
        "record_command": command,
        "record_options": None if command is None else command_options(command),
    }


def segment(
    started_at: dict[str, int], device: str, dataset_root: Path | None, dataset_repo_id: str | None
) -> dict[str, Any]:
    """The provenance of a training segment starting at the counters `started_at` (e.g.
    `{"env_steps": 0, "iteration": 0}`) on `device`; `dataset` is None for a run without
    demonstrations (RL on the env reward)."""
    return {
        "started_at": dict(started_at),
        "time": datetime.now(UTC).isoformat(timespec="seconds"),
        "source": source_revision(),
        "versions": versions(),
        "machine": machine(device),
        "dataset": None if dataset_root is None else dataset_fingerprint(dataset_root, dataset_repo_id),
    }


def with_segment(earlier: dict[str, Any] | None, new: dict[str, Any]) -> dict[str, Any]:
    """The provenance of a run: the segments of `earlier` (the provenance of the checkpoint it
    resumes, None for a new run) followed by `new`."""
    segments = earlier.get("segments") if isinstance(earlier, dict) else None
    return {"format": FORMAT, "segments": [*(segments if isinstance(segments, list) else []), new]}


# --- labels for reports and cards -------------------------------------------------------------


def commit_label(source: dict[str, Any] | None) -> str:
    """A segment's commit, shortened to 10 characters, `-dirty` where the checkout differed from
    it; `unknown` where none was recorded."""
    commit = (source or {}).get("commit")
    if not commit:
        return UNKNOWN
    return commit[:10] + ("-dirty" if (source or {}).get("dirty") else "")


def machine_label(machine_info: dict[str, Any] | None) -> str:
    """A segment's machine: its GPU's name for a CUDA run, else its CPU model."""
    machine_info = machine_info or {}
    return machine_info.get("gpu") or machine_info.get("cpu") or UNKNOWN


def dataset_label(dataset: dict[str, Any] | None) -> str:
    """A segment's dataset: the first 12 hex digits of its content hash, `none` for a run
    without one."""
    if dataset is None:
        return "none"
    return (dataset.get("sha256") or UNKNOWN)[:12]


def starts_unrecorded(provenance: dict[str, Any] | None) -> bool:
    """Whether the run's first steps have no provenance: none at all, or a first segment that
    starts past step 0 (a run begun before provenance was recorded, then resumed)."""
    segments = (provenance or {}).get("segments") or []
    if not segments:
        return True
    started = segments[0].get("started_at") or {}
    return any(isinstance(v, int) and v > 0 for v in started.values())


def labels(provenance: dict[str, Any] | None) -> dict[str, list[str]]:
    """The distinct commits, machines and datasets of a run's segments, in order, `unknown`
    first for the steps without provenance (`starts_unrecorded`)."""
    segments = (provenance or {}).get("segments") or []
    head = [UNKNOWN] if starts_unrecorded(provenance) else []
    return {
        "commits": list(dict.fromkeys([*head, *(commit_label(s.get("source")) for s in segments)])),
        "machines": list(dict.fromkeys([*head, *(machine_label(s.get("machine")) for s in segments)])),
        "datasets": list(dict.fromkeys([*head, *(dataset_label(s.get("dataset", {})) for s in segments)])),
    }
