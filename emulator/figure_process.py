"""The run report's figures drawn in a second process, started when the run starts.

Why: drawn in the run's own process, matplotlib's import (0.28 s) and the five figures (0.32 s) came after
the run: 0.63 s of the 1.26 s a 0.01 s `sbw-hil offline` took (measured in-process). Started with the run,
this process imports matplotlib while the run goes on; when the report submits the figures' data it draws
them (over two processes, itself and one forked from it, where it may use two CPUs) while the report writes
the rest. It runs `emulator.report_figures` on the same arrays (pickled), so the PNGs are the bytes the run's
own process would write. Any failure there (matplotlib missing, a figure that raises, the process gone)
raises `FigureError` in the run's process: the command ends with one line and exit status 70, as a figure
failing in process did.

The process ignores SIGINT and SIGTERM (a Ctrl-C at the terminal, or a signal to the process group,
reaches it too; the run's process catches them and finishes its report, figures included) and ends when
its stdin closes: when the run's process closes it, or dies.
"""

from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

if TYPE_CHECKING:
    from emulator.report_figures import FigureData

#: how the figures are split between the process and its forked helper (file names of
#: report_figures.FIGURES), by their drawing time measured for a 0.01 s demo: 85 + 63 ms against
#: 60-74 + 51 + 51 ms
FORKED_FIGURES = ("iq_tracking.png", "motor_angle.png")
#: a process that has not replied this long after its stdin closed is killed (s)
EXIT_WAIT_S = 10.0


class FigureError(RuntimeError):
    """The figure process failed or is gone."""


@dataclass(frozen=True)
class _Request:
    run_dir: str
    data: FigureData


@dataclass(frozen=True)
class _Reply:
    made: list[str]
    error: str | None


class FigureProcess:
    """The figure process of one run: `submit` its figures' data once, `result` gives the names drawn."""

    def __init__(self) -> None:
        # -c, not -m: the process's reply must pickle as emulator.figure_process._Reply, not __main__'s
        self._proc = subprocess.Popen(
            [sys.executable, "-c", "from emulator.figure_process import main; main()"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
        )

    def submit(self, run_dir: Path, data: FigureData) -> None:
        assert self._proc.stdin is not None
        try:
            pickle.dump(_Request(str(run_dir), data), self._proc.stdin, protocol=pickle.HIGHEST_PROTOCOL)
            self._proc.stdin.close()
        except OSError as exc:  # BrokenPipeError: the process is gone
            raise FigureError(f"the figure process is gone ({self._ended()}): {exc}") from None

    def result(self) -> list[str]:
        """The figures' file names in the report's order; `FigureError` if they could not be drawn."""
        assert self._proc.stdout is not None
        try:
            reply = pickle.load(self._proc.stdout)
        except Exception:  # noqa: BLE001 - EOF or garbage: the process died before it replied
            raise FigureError(f"the figure process ended without a reply ({self._ended()})") from None
        if not isinstance(reply, _Reply):
            raise FigureError("the figure process replied with something else than its reply")
        if reply.error is not None:
            raise FigureError(reply.error)
        return reply.made

    def close(self, kill: bool = False) -> None:
        """End the process: at once with `kill` (the run failed), else after it has replied."""
        if kill:
            self._proc.kill()
        for stream in (self._proc.stdin, self._proc.stdout):
            if stream is not None:
                stream.close()
        try:
            self._proc.wait(EXIT_WAIT_S)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()

    def _ended(self) -> str:
        try:
            status = self._proc.wait(EXIT_WAIT_S)
        except subprocess.TimeoutExpired:
            return "still running"
        return f"exit status {status}" if status >= 0 else f"signal {-status}"


@contextmanager
def started(enabled: bool) -> Iterator[FigureProcess | None]:
    """A started figure process when `enabled` and one can be started, else None (the report then draws
    in this process, or not at all); ended on the way out (killed when an exception leaves)."""
    process = None
    if enabled:
        try:
            process = FigureProcess()
        except OSError:
            pass
    try:
        yield process
    except BaseException:
        if process is not None:
            process.close(kill=True)
        raise
    if process is not None:
        process.close()


# --------------------------------------------------------------------------- the process's side
def _draw(run_dir: Path, data: FigureData) -> list[str]:
    """Every figure into `run_dir`: FORKED_FIGURES in a forked child when this process may use two CPUs."""
    from emulator.report_figures import FIGURES, write_figures

    if len(os.sched_getaffinity(0)) < 2:
        return write_figures(run_dir, data)
    here = tuple(name for name in FIGURES if name not in FORKED_FIGURES)
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: draw, say what went wrong (nothing: an empty message), leave at once
        os.close(read_fd)
        message = b""
        try:
            write_figures(run_dir, data, FORKED_FIGURES)
        except BaseException as exc:  # noqa: BLE001 - reported to the parent, which raises it
            message = f"{type(exc).__name__}: {exc}".encode() or b"?"
        os.write(write_fd, message)
        os._exit(0)
    os.close(write_fd)
    try:
        write_figures(run_dir, data, here)
    finally:
        with os.fdopen(read_fd, "rb") as child_says:
            message = child_says.read()
        _, status = os.waitpid(pid, 0)
    if message:
        raise FigureError(message.decode(errors="replace"))
    if status != 0:
        raise FigureError(f"the forked figure drawer ended with wait status {status}")
    return list(FIGURES)


def _skip_set_docstrings() -> None:
    """matplotlib builds the docstring of every Artist class's `set` method (a table of all its setters,
    `matplotlib.artist.kwdoc`) while it imports: 0.07 s of the 0.28 s import of the figures' part of it,
    measured. This process draws and never reads a docstring: it gets an empty one."""
    import matplotlib.artist

    matplotlib.artist.kwdoc = lambda artist: ""


def _serve(requests: BinaryIO, replies: BinaryIO) -> None:
    """Import matplotlib, then draw the one request that comes and reply."""
    error = None
    try:
        from emulator.report_figures import preload

        _skip_set_docstrings()
        preload()
    except Exception as exc:  # noqa: BLE001 - said in the reply, raised in the run's process
        error = f"{type(exc).__name__}: {exc}"
    try:
        request = pickle.load(requests)
    except EOFError:  # the run ended without figures (it failed, or was given none)
        return
    made: list[str] = []
    if error is None:
        try:
            made = _draw(Path(request.run_dir), request.data)
        except Exception as exc:  # noqa: BLE001
            error = f"{type(exc).__name__}: {exc}"
    pickle.dump(_Reply(made, error), replies, protocol=pickle.HIGHEST_PROTOCOL)
    replies.flush()


def main() -> None:
    for signum in (signal.SIGINT, signal.SIGTERM):  # the run's process handles these for the group
        signal.signal(signum, signal.SIG_IGN)
    replies = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())  # anything printed goes to stderr, not the reply
    _serve(sys.stdin.buffer, replies)
    replies.close()
    sys.stderr.flush()
    os._exit(0)  # no interpreter teardown (matplotlib's modules): the run's process waits for this exit
