"""``DIR/results.csv``: one row per finished run (and ``results.parquet`` when pyarrow is importable).

Columns, in order: ``run_id``, ``status`` (done / failed), ``reason``, ``seed``, one column per grid key
(named as the key), then the metrics of ``metrics.json`` flattened (``event<i>_<path>``: the i-th event,
1-based, nested keys joined by ``_``, e.g. ``event2_faulty_settling_time``; other scalars by their name),
then ``detection_<key>`` (the first gate fault's detection, see :mod:`emulator.campaign.measures`), then
where and how it ran: ``part`` (when the campaign has parts), ``mode``, ``worker`` (the Dask worker's
address), ``host``, ``pid``, ``wall_s``, ``files_on``. Empty cells are values that do not exist (no such
event, no detection, a failed run's metrics). The file is replaced atomically, so it is whole at any time.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path
from typing import Any

FIRST_COLUMNS = ("run_id", "status", "reason", "seed")
LAST_COLUMNS = ("part", "mode", "worker", "host", "pid", "wall_s", "files_on")
#: metrics.json keys that are not metrics (the run outcome goes to status/reason)
NOT_METRICS = {"events", "complete", "reason"}


def flatten(value: Any, prefix: str) -> dict[str, Any]:
    """Nested dicts joined by ``_`` under ``prefix``; lists of scalars stay values (written as JSON)."""
    if isinstance(value, dict):
        out: dict[str, Any] = {}
        for key, sub in value.items():
            out.update(flatten(sub, f"{prefix}_{key}" if prefix else str(key)))
        return out
    return {prefix: value}


def flatten_metrics(metrics: dict[str, Any]) -> dict[str, Any]:
    out = {
        key: value for key, value in metrics.items() if key not in NOT_METRICS and not isinstance(value, dict)
    }
    for i, event in enumerate(metrics.get("events", []), start=1):
        out.update(flatten(event, f"event{i}"))
    return out


def row_of(record: dict[str, Any], grid_keys: list[str], with_part: bool) -> dict[str, Any]:
    row: dict[str, Any] = {
        "run_id": record["run_id"],
        "status": record["status"],
        "reason": record.get("reason", ""),
        "seed": record.get("seed"),
    }
    point = record.get("point", {})
    row.update({key: point.get(key) for key in grid_keys})
    row.update(flatten_metrics(record.get("metrics", {})))
    row.update(flatten(record.get("measures", {}).get("detection", {}), "detection"))
    if with_part:
        row["part"] = record.get("part", "")
    for key in LAST_COLUMNS[1:]:
        row[key] = record.get(key)
    return row


def columns_of(rows: list[dict[str, Any]], grid_keys: list[str]) -> list[str]:
    fixed = list(FIRST_COLUMNS) + list(grid_keys)
    middle: list[str] = []
    seen = set(fixed) | set(LAST_COLUMNS)
    for row in rows:
        for key in row:
            if key not in seen:
                seen.add(key)
                middle.append(key)
    last = [c for c in LAST_COLUMNS if any(c in row for row in rows)]
    return fixed + middle + last


def listed(value: list | dict) -> str:
    """A list of strings as ``a+b`` (switches), anything else nested as JSON."""
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
        return "+".join(value)
    return json.dumps(value)


def cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    if isinstance(value, (list, dict)):
        return listed(value)
    return str(value)


def _replace(path: Path, write) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    write(tmp)
    os.replace(tmp, path)


def write_csv(path: Path, rows: list[dict[str, Any]], grid_keys: list[str]) -> None:
    columns = columns_of(rows, grid_keys)

    def write(tmp: Path) -> None:
        with tmp.open("w", newline="", encoding="utf-8") as fh:
            writer = csv.writer(fh)
            writer.writerow(columns)
            for row in rows:
                writer.writerow([cell(row.get(c)) for c in columns])

    _replace(path, write)


def write_parquet(path: Path, rows: list[dict[str, Any]], grid_keys: list[str]) -> bool:
    """results.parquet beside the CSV when pyarrow is importable (False when it is not). A column whose
    values have more than one type (a grid over strings and numbers) is written as strings."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False
    columns = columns_of(rows, grid_keys)
    arrays = {}
    for c in columns:
        values = [row.get(c) for row in rows]
        values = [listed(v) if isinstance(v, (list, dict)) else v for v in values]
        try:
            arrays[c] = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError):
            arrays[c] = pa.array([None if v is None else cell(v) for v in values], type=pa.string())
    _replace(path, lambda tmp: pq.write_table(pa.table(arrays), tmp))
    return True
