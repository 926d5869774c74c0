"""What every experiment script shares on its command line: exit codes, errors, signals.

* :class:`ExitCode` - one meaning per exit status (listed in each script's ``--help``).
* :class:`InputError` - bad input (a file, an option or a key): one line, exit 2.
* :func:`add_common_args` - ``--debug`` (show tracebacks).
* :func:`run_main` - runs a script's body: an input error is one line naming the file or
  option and key (exit 2, no traceback unless ``--debug``); SIGTERM is handled like Ctrl-C.
* :class:`StopRequest` - a first Ctrl-C / SIGTERM sets a flag that long loops poll at a
  clean point (so what ran so far can be written out); a second one interrupts at once.

Usable by any script: ``raise SystemExit(run_main(body, argv, parser))``.
"""

from __future__ import annotations

import argparse
import enum
import signal
import sys
import threading
import tomllib
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any
from auvsim.plant.trim import TrimError


class ExitCode(enum.IntEnum):
    """Exit statuses of the experiment scripts."""

    OK = 0
    #: the run failed (a controller or recording failure, a full disk, a bug): see the message
    FAILED = 1
    #: bad input: a file, option or key named in the message; nothing was run
    USAGE = 2
    #: the plant diverged (a physics result, recorded in full up to then)
    DIVERGED = 3
    #: interrupted by Ctrl-C or SIGTERM; what ran so far is kept (the folder ends in .incomplete)
    INTERRUPTED = 130


EXIT_CODES_HELP = "exit status: " + ", ".join(
    f"{int(c)} {text}" for c, text in (
        (ExitCode.OK, "done"),
        (ExitCode.FAILED, "the run failed (see the message)"),
        (ExitCode.USAGE, "bad input (the message names the file, option and key)"),
        (ExitCode.DIVERGED, "the plant diverged (everything up to then is written)"),
        (ExitCode.INTERRUPTED, "interrupted by Ctrl-C or SIGTERM (OUT.incomplete/ keeps what ran)"),
    ))


class InputError(ValueError):
    """Bad input to a script: the message names the file or option and the key."""


class RunFailed(RuntimeError):
    """A run could not finish for a reason that is not bad input (full disk, a failed sink)."""


class Interrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM, raised at a clean point; ``signal_name`` says which."""

    def __init__(self, signal_name: str = "SIGINT") -> None:
        super().__init__(signal_name)
        self.signal_name = signal_name


class StopRequest:
    """Ctrl-C and SIGTERM as a flag polled by long loops (:meth:`check`).

    The first signal sets the flag, so the loop stops at its next clean point and the
    caller writes what ran; a second signal raises :class:`Interrupted` at once.
    Install with :meth:`installed` (main thread only; elsewhere it is a no-op).
    """

    def __init__(self) -> None:
        self.signal_name: str | None = None

    @property
    def requested(self) -> bool:
        return self.signal_name is not None

    def check(self) -> None:
        """Raise :class:`Interrupted` if a stop was requested."""
        if self.signal_name is not None:
            raise Interrupted(self.signal_name)

    def _handler(self, signum: int, frame: Any) -> None:
        name = signal.Signals(signum).name
        if self.signal_name is not None:
            raise Interrupted(name)
        self.signal_name = name
        print(f"\n{name}: stopping at the next sample batch (again to stop at once)", file=sys.stderr)

    @contextmanager
    def installed(self) -> Iterator["StopRequest"]:
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        old = {s: signal.signal(s, self._handler) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield self
        finally:
            for s, h in old.items():
                signal.signal(s, h)


#: Errors that, raised while a script reads its inputs, are bad input rather than a bug.
#: (mpc raises ValueError naming the key; auvsim raises ScenarioError / StudyError / TrimError.)
def _input_error_types() -> tuple[type[BaseException], ...]:

    return (InputError, ValueError, TrimError, FileNotFoundError, IsADirectoryError, PermissionError,
            NotADirectoryError, tomllib.TOMLDecodeError)


@contextmanager
def reading_inputs(what: str = "") -> Iterator[None]:
    """Within this block, the errors of :func:`_input_error_types` become :class:`InputError`.

    ``what`` prefixes the message when the error itself does not name its source.
    """
    try:
        yield
    except InputError:
        raise
    except _input_error_types() as exc:
        msg = str(exc)
        if isinstance(exc, OSError) and exc.filename is not None:
            msg = f"{exc.filename}: {exc.strerror}"
        raise InputError(f"{what}{msg}" if what and what not in msg else msg) from exc


def add_common_args(ap: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """``--debug`` and the exit codes in ``--help``."""
    ap.add_argument("--debug", action="store_true", help="show the traceback of an error")
    ap.epilog = ((ap.epilog + "\n\n") if ap.epilog else "") + EXIT_CODES_HELP
    return ap


def run_main(body: Callable[[argparse.Namespace], int], args: argparse.Namespace) -> int:
    """Run ``body(args)``: input errors and failures as one line on stderr with their exit code.

    ``args.debug`` prints the traceback too. KeyboardInterrupt (Ctrl-C, SIGTERM) that
    reaches here is exit 130 without a traceback.
    """
    debug = bool(getattr(args, "debug", False))
    try:
        return int(body(args))
    except InputError as exc:
        if debug:
            traceback.print_exc()
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        return ExitCode.USAGE
    except RunFailed as exc:
        if debug:
            traceback.print_exc()
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        return ExitCode.FAILED
    except KeyboardInterrupt as exc:
        if debug:
            traceback.print_exc()
        print(f"interrupted ({getattr(exc, 'signal_name', 'SIGINT')})", file=sys.stderr)
        return ExitCode.INTERRUPTED


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def script_main(build_parser: Callable[[], argparse.ArgumentParser],
                body: Callable[[argparse.Namespace, list[str]], int], argv: list[str] | None = None) -> int:
    """A script's ``main``: parse ``argv`` and run ``body(args, command_line)`` under :func:`run_main`."""
    args = build_parser().parse_args(argv)
    cmd = [sys.argv[0], *(sys.argv[1:] if argv is None else argv)]
    return run_main(lambda a: body(a, cmd), args)


def guarded(main: Callable[[list[str] | None], int], argv: list[str] | None = None) -> int:
    """Run a script's own ``main(argv)`` with one-line errors (exit 2 for bad input, 1 for a
    failure, 130 for Ctrl-C/SIGTERM) for scripts that do not use :func:`script_main`.

    ``--debug`` anywhere in ``argv`` (default ``sys.argv[1:]``) is taken out and shows the
    traceback. Errors raised while the script reads its inputs are the usual kinds
    (ValueError naming the key, a missing file, a trim failure): all are bad input here.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]
    ns = argparse.Namespace(debug=debug)

    def body(_: argparse.Namespace) -> int:
        with reading_inputs():  # SIGTERM raises KeyboardInterrupt, as Ctrl-C does
            return int(main(argv))

    old = signal.signal(signal.SIGTERM, signal.default_int_handler) \
        if threading.current_thread() is threading.main_thread() else None
    try:
        return run_main(body, ns)
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)


class ArgumentParser(argparse.ArgumentParser):
    """argparse whose usage errors are one line (``error: --duration: ...``), exit 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        print(f"error: {message} (see --help)", file=sys.stderr)
        raise SystemExit(ExitCode.USAGE)


def positive_float(option: str) -> Callable[[str], float]:
    """An argparse type: a finite number > 0, the error naming ``option``."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} must be a number, got {text!r}") from None
        if not (v > 0 and v < float("inf")):
            raise argparse.ArgumentTypeError(f"{option} must be a finite number > 0, got {text!r}")
        return v

    return parse
