"""trace.csv's text for a block of rows, and the process that writes a long trace.

`format_block` turns a float64 block (rows x columns) into the CSV text a per-row `repr` writer gives:
ints as ints, bools as bools, floats as the shortest text that reads back to the same double, and a value
of another type (kept aside by the writer as its own `repr`) in place. A long run's blocks are formatted
by `python -m emulator.nodes.trace_format PATH`, a process of its own, so that the tick loop never waits
for it: formatting a 1024-row block of the 85-column trace takes 47 ms of one core, and formatted in a
thread of the plant it held the GIL for long enough to make realtime ticks 1025 and 2049 of a 1 kHz run
31-37 ms late (scripts/bench_realtime.py, before this module).

The pipe carries per block (in row order) a pickle of its column kinds, shape and kept-aside texts, then
the block's raw float64 bytes; the process appends each block's text to PATH and flushes it, so a reader
sees whole blocks as they come.
"""

from __future__ import annotations

import os
import pickle
import sys

import numpy as np

#: the kinds `format_block` knows; a column of any other type is formatted as a float and every value in
#: it comes from the writer's kept-aside texts
INT, BOOL, FLOAT = "int", "bool", "float"


def column_kind(value_type: type) -> str:
    """The formatting kind of a column whose first value has `value_type`."""
    if value_type is int:
        return INT
    if value_type is bool:
        return BOOL
    return FLOAT


def format_block(kinds: tuple[str, ...], block: np.ndarray, odd: dict[tuple[int, int], str]) -> str:
    """CSV lines (each ending in a newline) of `block`'s rows, column j formatted as `kinds[j]`; `odd`
    maps (row in the block, column) to the text of a value of another type than its column's."""
    if not len(block):
        return ""
    texts = []
    for j, kind in enumerate(kinds):
        column = block[:, j]
        if kind == INT:
            column = column.astype(np.int64)
        elif kind == BOOL:
            column = column.astype(bool)
        texts.append(list(map(repr, column.tolist())))
    for (row, j), text in odd.items():
        texts[j][row] = text
    return "\n".join(map(",".join, zip(*texts))) + "\n"


def _leave_realtime_scheduling() -> None:
    """The writer is no realtime task: an ordinary, niced process (a SCHED_FIFO parent's policy is
    inherited through fork and exec), so that it only takes CPU the bench's tick loops leave."""
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError):
        pass
    try:
        os.nice(5)
    except OSError:
        pass


def write_block(pipe, kinds: tuple[str, ...], block: np.ndarray, odd: dict[tuple[int, int], str]) -> None:
    """Send one block to the writer process: a pickle of its kinds, shape and kept-aside texts, then the
    block's float64 bytes as they are (a C-contiguous block: whole rows of the writer's buffer)."""
    pickle.dump((kinds, block.shape, odd), pipe, protocol=pickle.HIGHEST_PROTOCOL)
    data = np.ascontiguousarray(block, dtype=np.float64)
    if data.size:
        pipe.write(memoryview(data).cast("B"))
    pipe.flush()


def read_block(stream) -> tuple[tuple[str, ...], np.ndarray, dict[tuple[int, int], str]] | None:
    """The next block `write_block` sent, or None at the end of the stream."""
    try:
        kinds, shape, odd = pickle.load(stream)
    except EOFError:
        return None
    size = 8 * shape[0] * shape[1]
    data = stream.read(size)
    if len(data) != size:
        raise EOFError(f"a block of {size} bytes ended after {len(data)}")
    return kinds, np.frombuffer(data, dtype=np.float64).reshape(shape), odd


def serve(path: str, stream) -> None:
    """Append the text of every block read from `stream` to `path`, until the stream ends."""
    with open(path, "a", encoding="ascii", newline="", buffering=1 << 16) as fh:
        while (item := read_block(stream)) is not None:
            fh.write(format_block(*item))
            fh.flush()


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(
            "usage: python -m emulator.nodes.trace_format PATH  (blocks on stdin, as write_block sends them)",
            file=sys.stderr,
        )
        return 2
    _leave_realtime_scheduling()
    serve(argv[1], sys.stdin.buffer)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
