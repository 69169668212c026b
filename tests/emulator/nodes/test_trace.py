"""trace.csv's writer: the bytes of a per-row `repr` writer, whether a run's rows are formatted at the close
(shorter than a block) or by the writer process (emulator.nodes.trace_format), and a loud failure when
that process cannot take them."""

from __future__ import annotations

import math
import os
import signal

import numpy as np
import pytest

from emulator.nodes.trace import TraceWriteError, TraceWriter

EXTRA = ["x_extra"]


def _rows(n: int) -> list[dict]:
    """Rows with ints, bools, floats of every size, a nan, a column the rows lack and, in some rows, a value
    of another type than its column's first (a numpy scalar, an int in a float column)."""
    rng = np.random.default_rng(7)
    rows = []
    for k in range(n):
        row = {
            "t": k * 1e-3,
            "tick": k,
            "mode": k % 4,
            "m1_fault": bool(k % 3),
            "x_extra": float(rng.normal()),
        }
        row["m1_iq"] = float(rng.normal() * 10.0 ** int(rng.integers(-12, 12)))
        row["m2_iq"] = math.nan if k % 97 == 0 else 0.1 * k
        if k % 500 == 7:
            row["rack_x"] = np.float32(0.25)  # another type: its own repr
            row["m2_iq"] = 3  # an int in a float column
        rows.append(row)
    return rows


def _per_row_text(columns: list[str], rows: list[dict]) -> str:
    lines = [",".join(columns)]
    lines += [",".join(repr(row.get(c, math.nan)) for c in columns) for row in rows]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("n_rows", [0, 5, TraceWriter.CHUNK_ROWS, 2 * TraceWriter.CHUNK_ROWS + 17])
def test_the_file_has_the_bytes_of_a_per_row_repr_writer(tmp_path, n_rows):
    path = tmp_path / "trace.csv"
    writer = TraceWriter(path, EXTRA)
    rows = _rows(n_rows)
    for row in rows:
        writer.write(row)
    writer.close()
    writer.close()  # idempotent
    assert writer.rows == n_rows
    assert path.read_text(encoding="ascii") == _per_row_text(writer.columns, rows)


def test_a_writer_process_started_before_the_first_row_gives_the_same_file(tmp_path):
    """Realtime starts the process before its tick loop (`start_writer`), before any row's types are known."""
    path = tmp_path / "trace.csv"
    writer = TraceWriter(path, EXTRA)
    writer.start_writer()
    rows = _rows(TraceWriter.CHUNK_ROWS + 3)
    for row in rows:
        writer.write(row)
    writer.close()
    assert path.read_text(encoding="ascii") == _per_row_text(writer.columns, rows)


def test_a_writer_process_that_dies_makes_the_close_fail_loudly(tmp_path):
    path = tmp_path / "trace.csv"
    writer = TraceWriter(path, EXTRA)
    writer.start_writer()
    for row in _rows(TraceWriter.CHUNK_ROWS):  # the first block
        writer.write(row)
    os.kill(writer._formatter.pid, signal.SIGKILL)
    for row in _rows(3 * TraceWriter.CHUNK_ROWS):
        writer.write(row)
    with pytest.raises(TraceWriteError, match="the trace lacks rows"):
        writer.close()


def test_without_a_path_rows_are_counted_and_nothing_is_written(tmp_path):
    writer = TraceWriter(None, EXTRA)
    for row in _rows(2 * TraceWriter.CHUNK_ROWS + 1):
        writer.write(row)
    writer.close()
    assert writer.rows == 2 * TraceWriter.CHUNK_ROWS + 1
    assert list(tmp_path.iterdir()) == []
