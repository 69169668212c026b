"""trace.csv: one row per tick, bare column names in the first line, SI units, written as it goes.

Floats are written with `repr` (the shortest text that reads back to the same double), so equal runs give
byte-equal files and a reader loses nothing. `irms` is the contract's moving RMS (emulator.metrics).
"""

from __future__ import annotations

import math
from collections import deque
from pathlib import Path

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
    def __init__(self, path: str | Path | None, extra_columns: list[str]) -> None:
        base = contract_columns()
        self.columns = base + [c for c in extra_columns if c not in base]
        self.path = Path(path) if path is not None else None
        self._fh = None
        self.rows = 0
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "w", encoding="ascii", newline="", buffering=1 << 16)
            self._fh.write(",".join(self.columns) + "\n")

    def write(self, row: dict) -> None:
        """One row; a column the row lacks is written as nan. ints stay ints (tick, mode, flags)."""
        get = row.get
        nan = math.nan
        if self._fh is not None:
            self._fh.write(",".join([repr(get(col, nan)) for col in self.columns]))
            self._fh.write("\n")
        self.rows += 1

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None
