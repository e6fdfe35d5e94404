"""One writer per output: an exclusive lock held for the life of the process that writes it.

`exclusive(target, what)` takes an `fcntl.flock` lock on the hidden sibling file
`.<name>.lock` of `target` (a run folder, a dataset root, a local-hub repo). The lock lives in
the open file description, so the kernel releases it when the process exits, also on kill -9:
a stale lock file never blocks. A second writer fails at once with `BusyError`. The lock file
is removed on a clean release; parent folders created only for it are removed again when they
stay empty.

Leftovers that a killed writer may leave next to `target` (`.<name>.tmp-*` and
`.<name>.old-*` folders, see `clean_leftovers`) are safe to clean only while the lock is held.
"""

from __future__ import annotations

import contextlib
import fcntl
import logging
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

logger = logging.getLogger(__name__)


class BusyError(OSError):
    """Another live process holds the lock of the output this command would write."""


def lock_path(target: Path) -> Path:
    """The lock file of `target`: `.<name>.lock` in the same folder."""
    return target.parent / f".{target.name}.lock"


@contextlib.contextmanager
def exclusive(target: str | Path, what: str) -> Iterator[Path]:
    """Hold the exclusive lock of `target` (`what` names it in the error, e.g. "run folder")."""
    target = Path(target).expanduser().resolve()  # one lock per folder, whatever the path to it
    created = [p for p in reversed(target.parents) if not p.exists()]
    target.parent.mkdir(parents=True, exist_ok=True)
    path = lock_path(target)
    fd = _acquire(path, target, what, created)
    try:
        yield path
    finally:
        # Unlink while still holding the lock: a process that opened the old file before the
        # unlink sees that its inode is no longer the path's and tries again (see `_acquire`).
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
        os.close(fd)
        _remove_empty(created)


def _acquire(path: Path, target: Path, what: str, created: list[Path]) -> int:
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 64).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise BusyError(
                f"{what} {target} is being written by another process (pid {holder}); "
                "wait for it to finish or stop it first"
            ) from None
        except BaseException:
            os.close(fd)
            _remove_empty(created)
            raise
        try:
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
            return fd
        os.close(fd)  # the holder removed this file while we waited for it: take the new one


def _remove_empty(folders: list[Path]) -> None:
    for folder in reversed(folders):
        with contextlib.suppress(OSError):
            folder.rmdir()


def clean_leftovers(target: Path) -> list[Path]:
    """Remove what an interrupted writer of `target` left next to it; call only under its lock.

    A `.<name>.old-*` folder is the previous version of `target` set aside while a new one was
    renamed into place: if `target` is missing (killed between the two renames) the newest such
    folder is moved back, the rest are deleted. `.<name>.tmp-*` folders (unfinished new
    versions) are deleted. Returns the paths removed or restored."""
    target = Path(target).expanduser().absolute()
    parent = target.parent
    if not parent.is_dir():
        return []
    touched: list[Path] = []
    olds = sorted(parent.glob(f".{target.name}.old-*"), key=lambda p: p.stat().st_mtime)
    if olds and not target.exists():
        os.rename(olds.pop(), target)
        logger.warning("restored %s, which an interrupted replacement had set aside", target)
        touched.append(target)
    for leftover in [*olds, *parent.glob(f".{target.name}.tmp-*")]:
        if leftover.is_dir() and not leftover.is_symlink():
            shutil.rmtree(leftover, ignore_errors=True)
        else:
            leftover.unlink(missing_ok=True)
        logger.warning("removed %s, left behind by an interrupted write", leftover)
        touched.append(leftover)
    return touched
