"""What every command line does around its work (``@command``): SIGTERM stops it as Ctrl-C
does, SIGXFSZ is ignored, a standard output that is closed or whose reader went away never
ends it with a traceback, and a ``ConfigError`` is one line with exit code 2.

Exit codes (README, docs/outputs.md): 0 done; 2 bad input, or an output that cannot be written
(one line on stderr); 130 interrupted by Ctrl-C (SIGINT) and 143 by SIGTERM (``timeout``,
``docker stop``, batch schedulers), in both cases after saving what was finished; 141 when an
output asked for on standard output (``--export-xml -``) lost its reader.

* SIGTERM raises ``Terminated``, a ``KeyboardInterrupt``, in the main thread: every path that
  saves on Ctrl-C (a single run's partial trajectory, a sweep's finished runs, a suite's
  rows) saves on it too, and the exit code says which signal it was.
* SIGXFSZ (a write beyond ``ulimit -f``) would kill the process with a core dump; ignored,
  the write fails with EFBIG instead and ``ftf_mj.outputs`` reports it in one line.
* A reader of standard output that went away (``| head``) or a closed stream: the rest of
  the output is dropped, the work goes on and every file is still written.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import os
import signal
import sys
import threading
from collections.abc import Callable
from pathlib import Path

from ftf_mj.errors import ConfigError

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT
EXIT_PIPE = 141  # 128 + SIGPIPE: an output asked for on standard output lost its reader
EXIT_TERMINATED = 143  # 128 + SIGTERM


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are ConfigErrors (one line, exit code 2), not usage
    text."""

    def error(self, message: str):
        raise ConfigError(message)


def path_arg(text: str) -> Path:
    """An argparse type: a path, never the empty string (which would mean the current
    directory) nor one holding a NUL byte."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path is not allowed")
    if "\0" in text:
        raise argparse.ArgumentTypeError(f"the path {text!r} holds a NUL byte")
    return Path(text)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Ctrl-C would be."""


_state = {"depth": 0, "signal": None}


def _on_sigterm(signum, frame) -> None:
    _state["signal"] = signum
    raise Terminated(f"terminated by {signal.Signals(signum).name}")


class _Quiet:
    """A text stream that stops writing (into /dev/null) once its reader has gone away."""

    def __init__(self, inner, fd: int):
        self._inner, self._fd, self._gone = inner, fd, False

    @classmethod
    def wrap(cls, stream, fd: int):
        return stream if stream is None or isinstance(stream, cls) else cls(stream, fd)

    def _lost(self) -> None:
        self._gone = True
        with contextlib.suppress(OSError):  # the interpreter's last flush must not fail
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, self._fd)
            os.close(devnull)

    def write(self, text: str) -> int:
        if not self._gone:
            try:
                return self._inner.write(text)
            except (BrokenPipeError, ValueError):  # reader gone, or the stream closed
                self._lost()
        return len(text)

    def flush(self) -> None:
        if not self._gone:
            try:
                self._inner.flush()
            except (BrokenPipeError, ValueError):
                self._lost()

    def __getattr__(self, name):
        return getattr(self._inner, name)


def command(main: Callable[[list[str] | None], int]) -> Callable[[list[str] | None], int]:
    """Decorate a command line's ``main(argv) -> exit code`` (see the module docstring). A
    command called from another (``run`` -> ``suite``) runs inside the outer one's guard."""

    @functools.wraps(main)
    def guarded(argv: list[str] | None = None) -> int:
        if _state["depth"]:
            return main(argv)
        saved = {}
        if threading.current_thread() is threading.main_thread():
            if signal.getsignal(signal.SIGTERM) is not signal.SIG_IGN:  # ignored: kept so
                saved[signal.SIGTERM] = signal.signal(signal.SIGTERM, _on_sigterm)
            if hasattr(signal, "SIGXFSZ"):
                saved[signal.SIGXFSZ] = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        streams = sys.stdout, sys.stderr
        sys.stdout, sys.stderr = _Quiet.wrap(sys.stdout, 1), _Quiet.wrap(sys.stderr, 2)
        _state.update(depth=1, signal=None)
        try:
            try:
                code = main(argv)
            except ConfigError as exc:
                print(f"error: {exc}", file=sys.stderr)
                code = EXIT_BAD_INPUT
            except KeyboardInterrupt:
                print("interrupted", file=sys.stderr)
                code = EXIT_INTERRUPTED
            except BrokenPipeError:  # an output written into standard output lost its reader
                if isinstance(sys.stdout, _Quiet):
                    sys.stdout._lost()
                code = EXIT_PIPE
            with contextlib.suppress(Exception):
                sys.stdout.flush()
        finally:
            sys.stdout, sys.stderr = streams
            for signum, handler in saved.items():
                signal.signal(signum, handler)
            _state["depth"] = 0
        if code == EXIT_INTERRUPTED and _state["signal"] == signal.SIGTERM:
            code = EXIT_TERMINATED
        return code

    return guarded


__all__ = ["EXIT_BAD_INPUT", "EXIT_INTERRUPTED", "EXIT_PIPE", "EXIT_TERMINATED", "OneLineParser",
           "Terminated", "command", "path_arg"]
