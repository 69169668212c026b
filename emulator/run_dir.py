"""Reading a run directory for the report: its scenario.toml, JSON files, trace and recorded outcome, each
tolerant of what a killed run leaves (a missing file, a cut row, garbage) and saying what is wrong."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from emulator import metrics
from emulator.errors import UsageError
from emulator.outcome import RunOutcome

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib  # type: ignore[no-redef]


def read_scenario(run_dir: Path) -> dict[str, Any]:
    path = run_dir / "scenario.toml"
    try:
        scenario = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UsageError(f"{run_dir} is not a run directory (no scenario.toml)") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise UsageError(f"{path}: cannot read it ({exc})") from None
    for key, kind in (("name", str), ("duration_s", (int, float)), ("tick_s", (int, float))):
        if not isinstance(scenario.get(key), kind) or isinstance(scenario.get(key), bool):
            raise UsageError(f"{path}: '{key}' is missing or not a {getattr(kind, '__name__', 'number')}")
    if not 0 < scenario["tick_s"] < math.inf or not 0 < scenario["duration_s"] < math.inf:
        raise UsageError(f"{path}: duration_s and tick_s must be positive and finite")
    return scenario


def read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None


def recorded_outcome(run_dir: Path) -> RunOutcome | None:
    """The outcome the run itself wrote into metrics.json (kept when the report is recomputed)."""
    data = read_json(run_dir / "metrics.json")
    if isinstance(data, dict) and data.get("complete") is False:
        return RunOutcome.incomplete(str(data.get("reason") or "marked incomplete by the run"))
    return None


def load_trace(run_dir: Path) -> tuple[dict[str, np.ndarray] | None, bool, str | None]:
    """(trace or None, last row cut, why it could not be used)."""
    path = run_dir / "trace.csv"
    if not path.is_file():
        return None, False, "trace.csv is missing"
    try:
        trace, cut = metrics.load_trace(path)
    except (OSError, metrics.TraceError) as exc:
        return None, False, f"trace.csv unreadable: {exc}"
    missing = [c for c in REQUIRED_COLUMNS if c not in trace]
    if missing:
        return None, cut, f"trace.csv lacks the column {missing[0]}"
    return trace, cut, None


#: trace columns the report and the metrics read
REQUIRED_COLUMNS = (
    "t",
    "mode",
    "motor_angle_ref",
    *(
        f"m{m}_{c}"
        for m in (1, 2)
        for c in ("ia", "ib", "ic", "iq", "iq_ref", "id", "theta_m", "fault", "ecu_fault")
    ),
)
