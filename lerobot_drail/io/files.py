"""The one home for writing files atomically and for reading back the files the commands write.

Every file is written to a temporary sibling and renamed into place (`write_text_atomic`,
`write_json_atomic`), so a reader never sees half a file. Reading checks what it reads: a
truncated or empty weights file, or invalid JSON in a config or state file, is a
`CorruptFileError` (a ValueError: one `error: ...` line, exit status 2) that names the file
and what is wrong with it, raised before anything is loaded or written. A write that fails for
lack of space (a full disk, a quota, a file-size limit) is a `NoSpaceError` naming what was
being written (`reporting_full_disk`), also one error line.
"""

from __future__ import annotations

import errno
import json
import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any


class CorruptFileError(ValueError):
    """A file the commands wrote is unreadable: truncated, empty, invalid JSON, foreign."""


class NoSpaceError(OSError):
    """A write failed for lack of space: a full disk, a quota or a file-size limit."""


# errno values, and the words libraries use for them when they do not keep the errno (arrow,
# safetensors' Rust I/O errors, torch's stream writer).
_NO_SPACE_ERRNOS = {
    errno.ENOSPC: "no space left on device",
    errno.EDQUOT: "disk quota exceeded",
    errno.EFBIG: "file too large",
}
_NO_SPACE_WORDS = {
    "no space left on device": "no space left on device",
    "disk quota exceeded": "disk quota exceeded",
    "file too large": "file too large",
    "os error 28": "no space left on device",
    "os error 122": "disk quota exceeded",
    "os error 27": "file too large",
}


def no_space_reason(exc: BaseException) -> str | None:
    """ "no space left on device", "disk quota exceeded" or "file too large" when `exc` (or an
    exception it was raised from or during) is a write that failed for lack of space, else None."""
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, OSError) and exc.errno in _NO_SPACE_ERRNOS:
            return _NO_SPACE_ERRNOS[exc.errno]
        text = str(exc).lower()
        for words, reason in _NO_SPACE_WORDS.items():
            if words in text:
                return reason
        exc = exc.__cause__ or exc.__context__
    return None


@contextmanager
def reporting_full_disk(what: str, kept: str | Callable[[], str]) -> Iterator[None]:
    """Turn a write inside the block that fails for lack of space into one `NoSpaceError`:
    "cannot write `what`: <reason> (<the error>); `kept`" (`kept`, or what it returns, says
    what is left intact)."""
    try:
        yield
    except NoSpaceError:
        raise
    except BaseException as e:
        reason = no_space_reason(e)
        if reason is None:
            raise
        intact = kept() if callable(kept) else kept
        raise NoSpaceError(f"cannot write {what}: {reason} ({one_line(e)[:200]}); {intact}") from e


def one_line(exc: BaseException) -> str:
    """An exception's message on one line (its type name when it has none), for error messages."""
    return " ".join((str(exc) or type(exc).__name__).split())


def write_text_atomic(path: Path, text: str) -> None:
    """Write `path` via a temporary file in the same folder and an atomic rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        Path(tmp).write_text(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json_atomic(path: Path, data: Any) -> None:
    """`data` as indented JSON, written atomically (see `write_text_atomic`)."""
    write_text_atomic(path, json.dumps(data, indent=2))


def read_json(path: Path) -> Any:
    """The JSON content of `path`; a file that is not valid JSON is a `CorruptFileError`."""
    path = Path(path)
    text = path.read_text()
    if not text.strip():
        raise CorruptFileError(f"{path} is empty (expected JSON)")
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise CorruptFileError(f"{path} is not valid JSON ({e})") from None


def check_safetensors(path: Path) -> None:
    """Raise `CorruptFileError` unless `path` is a complete safetensors file (header and
    data fully present; the tensors themselves are not read)."""
    from safetensors import SafetensorError, safe_open

    path = Path(path)
    if path.stat().st_size == 0:
        raise CorruptFileError(f"{path} is empty (expected safetensors weights)")
    try:
        with safe_open(str(path), "pt"):
            pass
    except SafetensorError as e:
        raise CorruptFileError(f"{path} is truncated or not a safetensors file ({e})") from None


def check_folder(folder: Path, required: tuple[str, ...] = ()) -> None:
    """Check every `*.json` and `*.safetensors` file under `folder` (see `read_json`,
    `check_safetensors`) and that the `required` relative paths exist."""
    folder = Path(folder)
    for name in required:
        if not (folder / name).exists():
            raise CorruptFileError(f"{folder} is incomplete: {name} is missing")
    for path in sorted(folder.rglob("*")):
        if path.name.startswith(".") or not path.is_file():
            continue
        if path.suffix == ".json":
            read_json(path)
        elif path.suffix == ".safetensors":
            check_safetensors(path)


def dangling_link_error(link: Path) -> CorruptFileError:
    """The error for a `checkpoints/last` link whose target folder is gone: it names the
    checkpoints that do exist next to it, and how to point the link at one."""
    names = sorted(p.name for p in link.parent.iterdir() if p.name.isdigit() and p.is_dir())
    return CorruptFileError(
        f"{link} points to {os.readlink(link)}, which does not exist (checkpoints in {link.parent}: "
        f"{', '.join(names) or 'none'}); point it at one of them (ln -sfn <name> {link}) or pass that folder"
    )
