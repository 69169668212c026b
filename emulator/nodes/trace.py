"""trace.csv: one row per tick, bare column names in the first line, SI units.

Floats are written with `repr` (the shortest text that reads back to the same double), so equal runs give
byte-equal files and a reader loses nothing. `irms` is the contract's moving RMS (emulator.metrics).
"""

from __future__ import annotations

import math
import os
import queue
import subprocess
import sys
import threading
from collections import deque
from pathlib import Path

import numpy as np

from emulator.nodes.trace_format import column_kind, format_block, write_block

#: the stable columns (docs/contracts.md), in this order; the plant's extra columns follow
BASE_COLUMNS = ("t", "tick", "mode", "steer_ref", "motor_angle_ref", "rack_x", "delta_f")
MOTOR_COLUMNS = (
    "ia",
    "ib",
    "ic",
    "id",
    "iq",
    "iq_ref",
    "theta_m",
    "vd",
    "vq",
    "va",
    "vb",
    "vc",
    "theta_e",
    "omega_m",
    "torque",
    "load_torque",
    "irms",
    "fault",
    "ecu_fault",
)


def contract_columns() -> list[str]:
    cols = list(BASE_COLUMNS)
    for m in (1, 2):
        cols += [f"m{m}_{c}" for c in MOTOR_COLUMNS]
    return cols


class MovingRms:
    """sqrt(mean of (ia^2+ib^2+ic^2)/3 over the last n ticks, tick k included), exactly as metrics.py."""

    def __init__(self, n: int) -> None:
        self.window: deque[float] = deque(maxlen=n)

    def update(self, ia: float, ib: float, ic: float) -> float:
        self.window.append((ia * ia + ib * ib + ic * ic) / 3.0)
        return math.sqrt(max(0.0, math.fsum(self.window) / len(self.window)))


class TraceWriter:
    """trace.csv, with the formatting off the tick loop.

    `write(row)` only copies the row's values, in column order, into a preallocated float64 block
    (`CHUNK_ROWS` rows). From the first full block on, the blocks go, through a background thread that
    only feeds a pipe, to a process of their own (`emulator.nodes.trace_format`) that turns them into CSV
    and appends it to trace.csv; `close()` sends the last, partial block and waits for that process (a run
    shorter than one block formats its rows here, at the close). The file has exactly the bytes a per-row
    `repr` writer gives (tests/emulator/nodes/test_trace.py), while the tick loop pays only for the copy.
    A column's kind (int or float) is taken from the first row; a later value of another type keeps
    its own `repr` (kept aside), so no value is ever written differently. When the writer process fails,
    `close()` raises TraceWriteError: a trace with a gap is never left looking whole.
    """

    CHUNK_ROWS = 1024

    def __init__(self, path: str | Path | None, extra_columns: list[str]) -> None:
        base = contract_columns()
        self.columns = base + [c for c in extra_columns if c not in base]
        self.path = Path(path) if path is not None else None
        self.rows = 0
        self._chunk = np.empty((self.CHUNK_ROWS, len(self.columns)))
        self._in_chunk = 0
        self._types: tuple | None = None
        self._kinds: tuple[str, ...] = ()
        self._other_kinds: list[int] = []
        self._odd: dict[tuple[int, int], str] = {}  # (row, column index) -> repr of a value of another type
        self._spiller: threading.Thread | None = None
        self._spill_queue: queue.Queue | None = None
        self._formatter: subprocess.Popen | None = None
        self._failure: str | None = None
        #: the thread that writes the rows (the tick loop): the feeding thread takes on its scheduling
        self._owner_thread_id = threading.get_native_id()
        self._fh = None
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "w", encoding="ascii", newline="", buffering=1 << 16)
            self._fh.write(",".join(self.columns) + "\n")

    def write(self, row: dict) -> None:
        """One row; a column the row lacks is written as nan. ints stay ints (tick, mode, flags)."""
        get = row.get
        nan = math.nan
        values = [get(col, nan) for col in self.columns]
        types = tuple(map(type, values))
        if self._types is None:
            self._types = types
            self._kinds = tuple(map(column_kind, types))
            self._other_kinds = [j for j, t in enumerate(types) if t not in (int, float, bool)]
        elif types != self._types:
            self._keep_odd(values, types)
        for j in self._other_kinds:  # e.g. a numpy scalar: its own repr, as a per-row writer gives it
            self._odd[(self.rows, j)] = repr(values[j])
        self._chunk[self._in_chunk] = values
        self._in_chunk += 1
        self.rows += 1
        if self._in_chunk == self.CHUNK_ROWS:
            if self._fh is not None:
                self._spill_chunk()
            else:  # no file: the rows are only counted
                self._in_chunk = 0
                self._odd = {}

    def _keep_odd(self, values: list, types: tuple) -> None:
        for j, (t, first) in enumerate(zip(types, self._types)):
            if t is not first:
                self._odd[(self.rows, j)] = repr(values[j])

    def _take_block(self) -> tuple[tuple[str, ...], np.ndarray, dict[tuple[int, int], str]]:
        """The column kinds, the rows written since the last block and their kept-aside texts keyed by
        row in the block."""
        first_row = self.rows - self._in_chunk
        block = self._chunk[: self._in_chunk]
        odd = {(row - first_row, j): text for (row, j), text in self._odd.items()}
        self._odd = {}
        return self._kinds, block, odd

    def start_writer(self) -> None:
        """Start the writer process now rather than at the first full block: a realtime run calls this
        before its tick loop, so that neither the process's start (its interpreter and numpy import, about
        0.1 s of CPU) nor the fork competes with the ticks. The process is started here, in the caller's
        thread: started by the feeding thread, it was still starting inside the realtime tick loop, where
        that ordinary-priority thread held the GIL against the SCHED_FIFO tick loop."""
        if self._fh is None or self._spiller is not None:
            return
        self._fh.close()  # the header is written; the writer process appends from here on
        try:
            self._formatter = subprocess.Popen(
                [sys.executable, "-m", "emulator.nodes.trace_format", str(self.path)],
                stdin=subprocess.PIPE,
                env=_env_importing_this_package(),
                # its own session: a signal to the node's process group (the runner's stop, a terminal's
                # Ctrl-C) is for the node, which then closes the pipe; the writer ends at that end of input
                # with every row written, also when the node itself was killed
                start_new_session=True,
            )
            _widen_pipe(self._formatter.stdin)
        except OSError as exc:
            self._failure = f"could not start the trace writer process: {exc}"
        self._spill_queue = queue.Queue(maxsize=4)
        self._spiller = threading.Thread(target=self._spill_loop, name="trace-writer", daemon=True)
        self._spiller.start()

    def _spill_chunk(self) -> None:
        self.start_writer()
        self._spill_queue.put(self._take_block())
        self._chunk = np.empty_like(self._chunk)
        self._in_chunk = 0

    def _spill_loop(self) -> None:
        """The background thread: feed the writer process every block queued (the block's bytes go to the
        pipe as they are: the GIL is released while they are written, never held for a copy); after a
        failure, only drain the queue, so that the tick loop never blocks."""
        pipe = self._formatter.stdin if self._formatter is not None else None
        try:
            while (item := self._spill_queue.get()) is not None:
                _follow_scheduling(self._owner_thread_id)
                if self._failure is None:
                    try:
                        write_block(pipe, *item)
                    except Exception as exc:  # a broken pipe, or a bug: said at the close, never a hang
                        self._failure = f"the trace writer process stopped taking rows: {exc!r}"
        finally:
            if pipe is not None:
                try:
                    pipe.close()
                except OSError:
                    pass

    def close(self) -> None:
        """Write every row as CSV (idempotent); raise TraceWriteError when the writer process failed."""
        if self._fh is None:
            return
        if self._spiller is None:
            self._fh.write(format_block(*self._take_block()))
            self._fh.close()
            self._fh = None
            return
        self._fh = None
        self._spill_queue.put(self._take_block())
        self._spill_queue.put(None)
        self._spiller.join()
        status = self._formatter.wait() if self._formatter is not None else None
        if self._failure is None and status:
            self._failure = f"the trace writer process ended with status {status}"
        if self._failure is not None:
            raise TraceWriteError(f"{self.path}: {self._failure}; the trace lacks rows")


#: the pipe to the writer process holds this much (Linux's default is 64 KiB): a whole block (the 85-column
#: trace: 700 KB) then goes in one write, without waking the feeding thread for every 64 KiB the process takes
PIPE_BYTES = 1 << 20


def _widen_pipe(pipe) -> None:
    try:
        import fcntl

        fcntl.fcntl(pipe.fileno(), fcntl.F_SETPIPE_SZ, PIPE_BYTES)
    except (ImportError, AttributeError, OSError):  # not Linux, or above /proc/sys/fs/pipe-max-size
        pass


def _follow_scheduling(thread_id: int) -> None:
    """Give the calling thread the scheduling policy and priority of `thread_id` (Linux: a thread id is a
    task id). The feeding thread holds the GIL for moments; at an ordinary priority under a SCHED_FIFO
    tick loop it could be preempted by the other realtime nodes while holding it, and the tick loop then
    waited for the GIL: one realtime tick was 11.5 ms late, 8 ticks after a block (scripts/bench_realtime.py),
    and both ECUs' open-switch detectors took the stale duties of the catch-up for a fault."""
    try:
        policy = os.sched_getscheduler(thread_id)
        if policy != os.sched_getscheduler(0) or os.sched_getparam(thread_id) != os.sched_getparam(0):
            os.sched_setscheduler(0, policy, os.sched_getparam(thread_id))
    except (AttributeError, OSError):  # not Linux, or not permitted: stay as created
        pass


def _env_importing_this_package() -> dict[str, str]:
    """The environment with this checkout's root first on PYTHONPATH, so that the writer process imports
    the same `emulator` package however this one was started."""
    root = str(Path(__file__).resolve().parents[2])
    path = os.environ.get("PYTHONPATH")
    return {**os.environ, "PYTHONPATH": root + (os.pathsep + path if path else "")}


class TraceWriteError(RuntimeError):
    """trace.csv could not be written whole."""
