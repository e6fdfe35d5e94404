"""Shared entry-point plumbing of the `lerobot-drail-*` commands.

`cli_entry` turns a `@parser.wrap()`-decorated function into a console-script `main` that
prints expected failures as one `error: ...` line on stderr (no traceback) and exits non-zero:
2 for bad input (config values, paths, parse errors, corrupt files, an output another process is
writing) and for a write that ran out of space, 1 for a `CommandError`. An interrupt (Ctrl-C)
prints one `interrupted: ...` line (what the command says about continuing) and exits 130, as
shells do for SIGINT.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable, Sequence
from functools import wraps
from typing import Any

from draccus.utils import DecodingError, DraccusException, ParsingError

from lerobot_drail.io.files import NoSpaceError
from lerobot_drail.io.locks import BusyError

USAGE_EXIT_CODE = 2
INTERRUPT_EXIT_CODE = 130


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


def run_cli(fn: Callable[..., Any], argv: Sequence[str] | None = None, prog: str | None = None) -> None:
    """Run a `@parser.wrap()` function on `argv` (default: `sys.argv[1:]`) with CLI error handling."""
    saved_argv = sys.argv
    if argv is not None:
        program = prog or (saved_argv[0] if saved_argv else "lerobot-drail")
        sys.argv = [program, *argv]
    original_error = argparse.ArgumentParser.error
    # argparse prints the whole usage (hundreds of lines for LeRobot's policy registry) before
    # an unknown-flag error; one line and a pointer to --help is what a user needs.
    argparse.ArgumentParser.error = _one_line_parse_error  # type: ignore[method-assign]
    try:
        fn()
    except KeyboardInterrupt as e:
        print(f"interrupted{': ' + error_message(e) if e.args else ''}", file=sys.stderr)
        raise SystemExit(INTERRUPT_EXIT_CODE) from None
    except CommandError as e:
        fail(error_message(e), e.exit_code)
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


def _one_line_parse_error(self: argparse.ArgumentParser, message: str) -> None:
    fail(f"{message} (see --help)")


def _raised_in_module(exc: BaseException, module: str) -> bool:
    tb = exc.__traceback__
    if tb is None:
        return False
    while tb.tb_next is not None:
        tb = tb.tb_next
    return tb.tb_frame.f_globals.get("__name__") == module


def cli_entry(fn: Callable[..., Any]) -> Callable[..., None]:
    """Decorator: `main()` for the console script, `main(argv)` for tests, `main(cfg)` from code.

    Stack it above `@parser.wrap()`.
    """

    @wraps(fn)
    def main(argv: Sequence[str] | Any | None = None) -> None:
        if argv is None or (isinstance(argv, Sequence) and not isinstance(argv, str)):
            run_cli(fn, argv)
        else:
            run_cli(lambda: fn(argv))

    return main
