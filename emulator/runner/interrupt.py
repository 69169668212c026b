"""SIGINT and SIGTERM as a request to stop a run cleanly, never as a crash.

`Interrupt` is what a runner polls: set by the signal handlers that :func:`catch_signals` installs for
the duration of a command, it makes every runner stop its nodes, close its files (no cut last line) and
return, so that the command can still write nodes.json, metrics.json (``"complete": false``) and the
report, and exit 130 (SIGINT) or 143 (SIGTERM).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

HANDLED_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupt:
    """A stop request: which signal came first (None while there was none)."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signum: int | None = None

    def set(self, signum: int) -> None:
        if self.signum is None:
            self.signum = signum
        self.event.set()

    def is_set(self) -> bool:
        return self.event.is_set()


class Interrupted(Exception):
    """Raised inside a runner's wait when the run was interrupted; the runner catches it itself."""


class SignalStop(Exception):
    """Raised by the handler of ``catch_signals(raise_stop=True)``: a command blocked in a library's wait
    (a Dask campaign) stops there at once; what it finished stays. ``exit_status`` = 128 + the signal."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        self.signal_name = signal.Signals(signum).name
        self.exit_status = 128 + signum
        super().__init__(self.signal_name)


@contextlib.contextmanager
def catch_signals(raise_stop: bool = False) -> Iterator[Interrupt]:
    """SIGINT/SIGTERM set the yielded Interrupt instead of killing the process (and, with ``raise_stop``,
    raise :class:`SignalStop` where the main thread is); the previous handlers come back afterwards.
    Outside the main thread (where Python cannot install handlers) nothing is caught."""
    interrupt = Interrupt()
    if threading.current_thread() is not threading.main_thread():
        yield interrupt
        return
    previous = {sig: signal.getsignal(sig) for sig in HANDLED_SIGNALS}

    def handler(signum, _frame) -> None:
        interrupt.set(signum)
        if raise_stop:
            raise SignalStop(signum)

    for sig in HANDLED_SIGNALS:
        signal.signal(sig, handler)
    try:
        yield interrupt
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
