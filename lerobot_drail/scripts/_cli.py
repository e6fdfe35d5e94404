"""Shared entry-point plumbing of the `lerobot-drail-*` commands.

`cli_entry` turns a `@parser.wrap()`-decorated function into a console-script `main` that
prints expected failures as one `error: ...` line on stderr (no traceback) and exits non-zero:
2 for bad input (config values, paths, parse errors, corrupt files, an output another process is
writing) and for a write that ran out of space, 1 for a `CommandError`, 3 for a training run
that diverged (`DivergenceError`). An interrupt (Ctrl-C) prints one `interrupted: ...` line
(what the command says about continuing) and exits 130, as shells do for SIGINT; SIGTERM (what schedulers, Ray and container stops send)
stops the command the same way, with one `terminated: ...` line and exit status 143 (128 + 15).

Commands made with `cli_entry(fn, named_configs=...)` also take `--config=<name>`, a config
shipped with the package named without a path (`--config=maze/drail` is `configs/maze/drail.yaml`
of the installation, `lerobot_drail.io.package_files`), which becomes LeRobot's `--config_path`.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from functools import wraps
from types import FrameType
from typing import Any

from draccus.utils import DecodingError, DraccusException, ParsingError

from lerobot_drail.io.files import NoSpaceError
from lerobot_drail.io.locks import BusyError
from lerobot_drail.runs.divergence import DivergenceError

USAGE_EXIT_CODE = 2
DIVERGENCE_EXIT_CODE = 3
INTERRUPT_EXIT_CODE = 130  # 128 + SIGINT
TERMINATE_EXIT_CODE = 143  # 128 + SIGTERM


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread as Ctrl-C raises KeyboardInterrupt, so that every
    cleanup written for an interrupt runs for it too."""


class CommandError(Exception):
    """An expected failure that is not the user's input (exit code 1, no traceback)."""

    exit_code = 1


# Errors that mean "the input was wrong": config values, paths, unknown names, parse errors.
INPUT_ERRORS: tuple[type[BaseException], ...] = (
    ValueError,  # includes UnknownTaskError, DatasetError, CorruptFileError
    FileExistsError,
    BusyError,
    FileNotFoundError,
    NotADirectoryError,
    NoSpaceError,  # a full disk, a quota or a file-size limit while writing
    KeyError,  # e.g. draccus' unknown `--x.type=` choice
    DraccusException,  # config-file and value parse errors
)


def import_task_modules() -> None:
    """Imports the task modules so that they register themselves."""
    importlib.import_module("lerobot_drail.tasks")


def error_message(exc: BaseException) -> str:
    """One line describing `exc` (KeyError's repr quotes are dropped)."""
    if isinstance(exc, KeyError) and len(exc.args) == 1:
        msg = str(exc.args[0])
    else:
        msg = str(exc) or type(exc).__name__
    if isinstance(exc, DraccusException) and (cause := _validation_cause(exc)) is not None:
        # draccus wraps a config's own validation error ("Couldn't instantiate class ...", once
        # more for an optional or union field): the cause says what is wrong.
        msg = error_message(cause)
    return " ".join(msg.split())


def _validation_cause(exc: BaseException) -> BaseException | None:
    """The first ValueError or TypeError that is not draccus's own in `exc`'s cause chain."""
    cause = exc.__cause__
    while cause is not None:
        if isinstance(cause, ValueError | TypeError) and not isinstance(cause, DraccusException):
            return cause
        cause = cause.__cause__
    return None


def _instantiation_error(exc: BaseException | None) -> BaseException | None:
    """The error a config class raised on construction, if draccus's "Couldn't instantiate
    class ..." is in `exc`'s cause chain (a value draccus could not parse gives None)."""
    while exc is not None:
        if isinstance(exc, ParsingError) and not isinstance(exc, DecodingError):
            return _validation_cause(exc)
        exc = exc.__cause__
    return None


def fail(msg: str, exit_code: int = USAGE_EXIT_CODE) -> None:
    """Print `error: msg` on stderr and exit."""
    print(f"error: {' '.join(msg.split())}", file=sys.stderr)
    raise SystemExit(exit_code)


CONFIG_FLAG = "--config"
CONFIG_PATH_FLAG = "--config_path"
RUN_CONFIGS = "run"
SWEEP_CONFIGS = "sweep"


def resolve_named_config(args: Sequence[str], kind: str) -> list[str]:
    """`args` with `--config=<name>` (or `--config <name>`) replaced by `--config_path=<file>`
    of the packaged `kind` config (`RUN_CONFIGS` or `SWEEP_CONFIGS`); raises ValueError for an
    unknown name (listing the available ones) or with `--config_path` given too."""
    from lerobot_drail.io.package_files import config_path

    out: list[str] = []
    names: list[str] = []
    rest = list(args)
    while rest:
        arg = rest.pop(0)
        if arg == CONFIG_FLAG and rest:
            names.append(rest.pop(0))
        elif arg.startswith(f"{CONFIG_FLAG}="):
            names.append(arg.split("=", 1)[1])
        else:
            out.append(arg)
    if not names:
        return out
    if len(names) > 1:
        raise ValueError(f"give {CONFIG_FLAG} once, got {len(names)}")
    if any(a == CONFIG_PATH_FLAG or a.startswith(f"{CONFIG_PATH_FLAG}=") for a in out):
        raise ValueError(f"give {CONFIG_FLAG}=<name> or {CONFIG_PATH_FLAG}=<file>, not both")
    return [f"{CONFIG_PATH_FLAG}={config_path(names[0], sweeps=kind == SWEEP_CONFIGS)}", *out]


class _NoCudaRuntimeNotice(logging.Filter):
    """Drops torch's "No CUDA runtime is found, using CUDA_HOME=..." warning, which torch.compile
    prints on a CPU-only machine that has a CUDA toolkit installed: the commands run on the CPU
    unless told otherwise, and a requested GPU that is missing fails with its own error."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.msg).startswith("No CUDA runtime is found")


def _quiet_cuda_notice() -> None:
    torch_logger = logging.getLogger("torch.utils.cpp_extension")
    if not any(isinstance(f, _NoCudaRuntimeNotice) for f in torch_logger.filters):
        torch_logger.addFilter(_NoCudaRuntimeNotice())


def run_cli(
    fn: Callable[..., Any],
    argv: Sequence[str] | None = None,
    prog: str | None = None,
    whole_process: bool = False,
    named_configs: str | None = None,
) -> None:
    """Run a `@parser.wrap()` function on `argv` (default: `sys.argv[1:]`) with CLI error handling.
    `whole_process`: the command is the process's (a console script), which ignores SIGINT and
    SIGTERM from its end on, rather than restoring their handlers (a signal between the two would
    end it without its line). With `named_configs` (`RUN_CONFIGS`, `SWEEP_CONFIGS`)
    `--config=<name>` is resolved first."""
    _quiet_cuda_notice()
    saved_argv = sys.argv
    if argv is not None:
        program = prog or (saved_argv[0] if saved_argv else "lerobot-drail")
        sys.argv = [program, *argv]
    original_error = argparse.ArgumentParser.error
    # argparse prints the whole usage (hundreds of lines for LeRobot's policy registry) before
    # an unknown-flag error; one line and a pointer to --help is what a user needs.
    argparse.ArgumentParser.error = _one_line_parse_error  # type: ignore[method-assign]
    received: list[int] = []
    try:
        with _signals_stop_the_command(received, restore=not whole_process):
            if named_configs is not None:
                sys.argv = [sys.argv[0], *resolve_named_config(sys.argv[1:], named_configs)]
            fn()
    except KeyboardInterrupt as e:
        # Ray turns any interrupt raised inside its blocking calls into a plain KeyboardInterrupt.
        terminated = isinstance(e, Terminated) or received == [signal.SIGTERM]
        word = "terminated" if terminated else "interrupted"
        print(f"{word}{': ' + error_message(e) if e.args else ''}", file=sys.stderr)
        raise SystemExit(TERMINATE_EXIT_CODE if terminated else INTERRUPT_EXIT_CODE) from None
    except CommandError as e:
        fail(error_message(e), e.exit_code)
    except DivergenceError as e:
        fail(error_message(e), DIVERGENCE_EXIT_CODE)
    except INPUT_ERRORS as e:
        fail(error_message(e))
    except SystemExit as e:
        # LeRobot's parser prints its own `error: ...` line for a value it cannot decode and
        # exits 1; bad input exits 2 here (argparse's own usage errors already do).
        if e.code == 1 and _raised_in_module(e, "lerobot.configs.parser"):
            # Its line for a config that rejected a value (an optional or union field such as
            # `reward_model`) names only the class; the config's own message says why.
            if (cause := _instantiation_error(e.__context__)) is not None:
                fail(error_message(cause))
            raise SystemExit(USAGE_EXIT_CODE) from None
        raise
    finally:
        sys.argv = saved_argv
        argparse.ArgumentParser.error = original_error  # type: ignore[method-assign]


@contextlib.contextmanager
def _signals_stop_the_command(received: list[int], restore: bool) -> Iterator[None]:
    """While the command runs (in the main thread): SIGTERM raises `Terminated`, and SIGINT, where
    Python handles it, KeyboardInterrupt; the signal is appended to `received`. A signal that the
    process inherited ignored stays ignored (a background job of a non-interactive shell ignores
    SIGINT: SIGTERM is its stop signal). After the first, further signals are ignored, so that
    the command's cleanup runs to its end and prints one line. At the end the handlers are
    restored (`restore`) or left ignoring the signals."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    python_default = {signal.SIGINT: signal.default_int_handler, signal.SIGTERM: signal.SIG_DFL}
    previous = {signum: signal.getsignal(signum) for signum in python_default}
    handled = [signum for signum, handler in previous.items() if handler == python_default[signum]]

    def ignore(signum: int, frame: FrameType | None) -> None:
        pass

    def stop(signum: int, frame: FrameType | None) -> None:
        for s in handled:
            signal.signal(s, ignore)
        received.append(signum)
        raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()

    for signum in handled:
        signal.signal(signum, stop)
    try:
        yield
    finally:
        for signum in handled:
            # SIG_IGN rather than `ignore`: Python's finalisation resets its own handlers to the
            # default action, which would let a signal in the process's last moments end it.
            signal.signal(signum, previous[signum] if restore else signal.SIG_IGN)


def _one_line_parse_error(self: argparse.ArgumentParser, message: str) -> None:
    fail(f"{message} (see --help)")


def _raised_in_module(exc: BaseException, module: str) -> bool:
    tb = exc.__traceback__
    if tb is None:
        return False
    while tb.tb_next is not None:
        tb = tb.tb_next
    return tb.tb_frame.f_globals.get("__name__") == module


def cli_entry(fn: Callable[..., Any], named_configs: str | None = None) -> Callable[..., None]:
    """`main()` for the console script, `main(argv)` for tests, `main(cfg)` from code; with
    `named_configs` (`RUN_CONFIGS`, `SWEEP_CONFIGS`) the command line takes `--config=<name>`.

    Apply it to a `@parser.wrap()` function.
    """

    @wraps(fn)
    def main(argv: Sequence[str] | Any | None = None) -> None:
        if argv is None or (isinstance(argv, Sequence) and not isinstance(argv, str)):
            run_cli(fn, argv, whole_process=argv is None, named_configs=named_configs)
        else:
            run_cli(lambda: fn(argv))

    return main
