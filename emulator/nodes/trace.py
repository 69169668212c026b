"""trace.csv: one row per tick, bare column names in the first line, SI units.

Floats are written with `repr` (the shortest text that reads back to the same double), so equal runs give
byte-equal files and a reader loses nothing. `irms` is the contract's moving RMS (emulator.metrics).
"""

from __future__ import annotations

import math
import queue
import threading
from collections import deque
from pathlib import Path

import numpy as np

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
    (`CHUNK_ROWS` rows); a full block is turned into CSV text, column by column (`repr` of each value,
    ints as ints), and appended to trace.csv by a background thread; `close()` writes the last, partial
    block. The file has exactly the bytes a per-row `repr` writer gives (tests/bench), while the tick loop
    pays only for the copy.
    A column's kind (int or float) is taken from the first row; a later value of another type keeps
    its own `repr` (kept aside), so no value is ever written differently.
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
        self._other_kinds: list[int] = []
        self._odd: dict[tuple[int, int], str] = {}  # (row, column index) -> repr of a value of another type
        self._spiller: threading.Thread | None = None
        self._spill_queue: queue.Queue | None = None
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
            self._other_kinds = [j for j, t in enumerate(types) if t not in (int, float, bool)]
        elif types != self._types:
            self._keep_odd(values, types)
        for j in self._other_kinds:  # e.g. a numpy scalar: its own repr, as a per-row writer gives it
            self._odd[(self.rows, j)] = repr(values[j])
        self._chunk[self._in_chunk] = values
        self._in_chunk += 1
        self.rows += 1
        if self._in_chunk == self.CHUNK_ROWS and self._fh is not None:
            self._spill_chunk()

    def _keep_odd(self, values: list, types: tuple) -> None:
        for j, (t, first) in enumerate(zip(types, self._types)):
            if t is not first:
                self._odd[(self.rows, j)] = repr(values[j])

    def _spill_chunk(self) -> None:
        if self._spiller is None:
            self._spill_queue = queue.Queue(maxsize=4)
            self._spiller = threading.Thread(target=self._spill_loop, name="trace-writer", daemon=True)
            self._spiller.start()
        self._spill_queue.put((self._chunk, self.rows - self._in_chunk))
        self._chunk = np.empty_like(self._chunk)
        self._in_chunk = 0

    def _spill_loop(self) -> None:
        while True:
            item = self._spill_queue.get()
            if item is None:
                return
            block, first_row = item
            self._write_block(block, first_row)
            self._fh.flush()  # a reader (a progress bar, a user's tail -f) sees whole chunks as they come

    def close(self) -> None:
        """Write every row as CSV (idempotent)."""
        if self._fh is None:
            return
        if self._spiller is not None:
            self._spill_queue.put(None)
            self._spiller.join()
        self._write_block(self._chunk[: self._in_chunk], self.rows - self._in_chunk)
        self._fh.close()
        self._fh = None

    def _write_block(self, block: np.ndarray, first_row: int) -> None:
        if not len(block):
            return
        texts = []
        for j, kind in enumerate(self._types):
            column = block[:, j]
            if kind is int:
                column = column.astype(np.int64)
            elif kind is bool:
                column = column.astype(bool)
            texts.append(list(map(repr, column.tolist())))
        for (row, j), text in tuple(self._odd.items()):  # one C call: safe while the tick loop adds
            if first_row <= row < first_row + len(block):
                texts[j][row - first_row] = text
        self._fh.write("\n".join(map(",".join, zip(*texts))))
        self._fh.write("\n")
