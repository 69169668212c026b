"""The metrics of docs/contracts.md, computed from a run's `trace.csv` and its scenario.

Anyone can recompute these from the trace; the definitions here are the contract's, word for word:

- `irms` of a motor at tick k: sqrt of the mean of (ia^2 + ib^2 + ic^2)/3 over the last n = round(W/Ts)
  ticks, tick k included (over ticks 0..k while k < n), W = `rms_window_s` (default 0.02 s);
- mismatch d(t) = m1_irms - m2_irms;
- one event per load step or fault (simultaneous ones are one event), ordered by t0, with
  `peak_mismatch` (the d with the largest |d| in [t0, t0 + 0.2 s], signed), `steady_mismatch` (RMS of d
  over the last 0.05 s before the next event's t0 or the run's end) and, for faults, per motor
  (`normal`, `faulty`) `peak_irms` (max irms from t0 on) and `settling_time` (from t0 until irms last
  enters and then stays in the band max(0.05 |F - irms(t0)|, 0.05 A) around F = mean irms over the last
  10 % of the run; null if outside the band at the run's end), `surge_irms` = peak_irms - irms(t0), and
  in `normal` `chatter_a` = RMS over the rows k with t_k >= duration_s - 0.5 s of iq(k) minus the mean of
  iq over rows k-5..k+5 of the whole trace (fewer where the trace begins or ends).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from emulator.outcome import last_line_complete

RMS_WINDOW_S = 0.02
PEAK_WINDOW_S = 0.2
STEADY_WINDOW_S = 0.05
#: tolerance when comparing row times with event times (rows are at multiples of the tick)
_T_EPS = 1e-9


class TraceError(ValueError):
    """trace.csv cannot be read (one line saying where and why)."""


def load_trace(path: str | Path) -> tuple[dict[str, np.ndarray], bool]:
    """trace.csv -> (column name -> float array, whether the last row was cut and dropped).

    A last row that is cut (a run killed while writing it: too few fields, a half number) is dropped and
    reported; a bad row anywhere else, a missing header or a non-text file raises TraceError."""
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            lines = list(csv.reader(fh))
    except (UnicodeDecodeError, csv.Error) as exc:
        raise TraceError(f"{path}: not a CSV text file ({exc})") from None
    if not lines or not lines[0]:
        raise TraceError(f"{path}: no header line")
    header = lines[0]
    rows = []
    cut = False
    body = [(number, row) for number, row in enumerate(lines[1:], start=2) if row]
    for index, (number, row) in enumerate(body):
        try:
            if len(row) != len(header):
                raise ValueError(f"{len(row)} fields, the header has {len(header)}")
            rows.append([float(v) for v in row])
        except ValueError as exc:
            if index == len(body) - 1:
                cut = True
                break
            raise TraceError(f"{path}: line {number}: {exc}") from None
    if not cut and body and not last_line_complete(Path(path)):
        rows.pop()  # the last row's text may be a prefix of a longer number: do not trust it
        cut = True
    table = np.array(rows, dtype=float).reshape(len(rows), len(header))
    return {name: table[:, i] for i, name in enumerate(header)}, cut


def read_trace(path: str | Path) -> dict[str, np.ndarray]:
    """trace.csv -> column name -> float array (a cut last row dropped)."""
    return load_trace(path)[0]


def moving_irms(ia: np.ndarray, ib: np.ndarray, ic: np.ndarray, n: int) -> np.ndarray:
    """sqrt(mean over the last n ticks (k included; 0..k while k < n) of (ia^2+ib^2+ic^2)/3)."""
    p = (ia * ia + ib * ib + ic * ic) / 3.0
    csum = np.concatenate(([0.0], np.cumsum(p)))
    k = np.arange(len(p))
    start = np.maximum(0, k - n + 1)
    mean = (csum[k + 1] - csum[start]) / (k + 1 - start)
    return np.sqrt(np.maximum(mean, 0.0))


def rms_window_ticks(window_s: float, tick_s: float) -> int:
    return max(1, int(round(window_s / tick_s)))


@dataclass(frozen=True)
class EventSpec:
    name: str
    t0: float
    kind: str  # "load_step" or "fault"
    faulty_motor: int | None = None


def events_of(scenario: dict[str, Any]) -> list[EventSpec]:
    """Load steps and motor faults of a resolved scenario, simultaneous ones merged, ordered by t0."""
    raw: list[EventSpec] = []
    for entry in scenario.get("load", []):
        raw.append(EventSpec(f"load {entry['torque_nm']:g} Nm", float(entry["t"]), "load_step"))
    for fault in scenario.get("faults", []):
        motor = fault_motor(fault)
        if motor is None:
            continue
        raw.append(EventSpec(f"{fault['kind']} motor {motor}", float(fault["t"]), "fault", motor))
    merged: list[EventSpec] = []
    for ev in sorted(raw, key=lambda e: e.t0):
        if merged and abs(merged[-1].t0 - ev.t0) < 1e-9:
            prev = merged[-1]
            kind = "fault" if "fault" in (prev.kind, ev.kind) else "load_step"
            motor = prev.faulty_motor if prev.faulty_motor is not None else ev.faulty_motor
            if prev.name != ev.name:
                merged[-1] = EventSpec(f"{prev.name} + {ev.name}", prev.t0, kind, motor)
            else:
                merged[-1] = EventSpec(prev.name, prev.t0, kind, motor)
        else:
            merged.append(ev)
    return merged


def fault_motor(fault: dict[str, Any]) -> int | None:
    """The motor a fault hits: a gate fault's motor, or the motor of a killed/frozen ECU."""
    if fault["kind"] == "gate_open":
        return int(fault["motor"])
    if fault["kind"] in ("node_kill", "node_freeze") and fault.get("node") in ("ecu1", "ecu2"):
        return int(fault["node"][-1])
    return None


def _index_at(t: np.ndarray, t0: float) -> int:
    """First row with t >= t0."""
    return int(np.searchsorted(t, t0 - _T_EPS, side="left"))


def settling_time(t: np.ndarray, irms: np.ndarray, t0: float) -> float | None:
    n = len(t)
    i0 = _index_at(t, t0)
    if i0 >= n:
        return None
    tail = irms[n - max(1, int(math.ceil(0.1 * n))) :]
    final = float(np.mean(tail))
    band = max(0.05 * abs(final - irms[i0]), 0.05)
    outside = np.nonzero(np.abs(irms[i0:] - final) > band)[0]
    if len(outside) == 0:
        return 0.0
    last_out = i0 + int(outside[-1])
    if last_out >= n - 1:
        return None
    return float(t[last_out + 1] - t0)


CHATTER_TAIL_S = 0.5
CHATTER_HALF_WIDTH_ROWS = 5


def chatter_a(t: np.ndarray, iq: np.ndarray, duration_s: float) -> float | None:
    """RMS over rows with t >= duration_s - 0.5 s of iq(k) minus the mean of iq over rows k-5..k+5
    (clipped to the trace); None if no row is in that tail."""
    n = len(iq)
    h = CHATTER_HALF_WIDTH_ROWS
    csum = np.concatenate(([0.0], np.cumsum(iq)))
    k = np.arange(n)
    lo = np.maximum(0, k - h)
    hi = np.minimum(n, k + h + 1)
    local_mean = (csum[hi] - csum[lo]) / (hi - lo)
    tail = t >= duration_s - CHATTER_TAIL_S - _T_EPS
    if not np.any(tail):
        return None
    return float(np.sqrt(np.mean((iq[tail] - local_mean[tail]) ** 2)))


def peak_and_steady(
    t: np.ndarray, d: np.ndarray, t0: float, t_next: float
) -> tuple[float | None, float | None]:
    """(peak, steady) of a difference signal d for the event at t0: the signed d of largest |d| in
    [t0, t0 + PEAK_WINDOW_S], and the RMS of d over the last STEADY_WINDOW_S before t_next (the next event
    or the run's end); None where the window holds no row. Same unit as d (A for the current mismatch)."""
    i0 = _index_at(t, t0)
    i1 = int(np.searchsorted(t, t0 + PEAK_WINDOW_S + _T_EPS, side="right"))
    window = d[i0:i1]
    peak = float(window[np.argmax(np.abs(window))]) if len(window) else None
    steady_part = d[_index_at(t, t_next - STEADY_WINDOW_S) : _index_at(t, t_next)]
    steady = float(np.sqrt(np.mean(steady_part**2))) if len(steady_part) else None
    return peak, steady


def compute(
    trace: dict[str, np.ndarray], scenario: dict[str, Any], rms_window_s: float = RMS_WINDOW_S
) -> dict[str, Any]:
    # here, not at import: the report's figure process imports this module and needs no protocol (0.02 s)
    from emulator.protocol.bench import other_motor

    t = trace["t"]
    tick_s = float(scenario["tick_s"])
    n_win = rms_window_ticks(rms_window_s, tick_s)
    irms = {m: moving_irms(trace[f"m{m}_ia"], trace[f"m{m}_ib"], trace[f"m{m}_ic"], n_win) for m in (1, 2)}
    d = irms[1] - irms[2]
    t_end = float(t[-1]) + tick_s if len(t) else 0.0
    every = events_of(scenario)
    events = [ev for ev in every if ev.t0 < t_end - _T_EPS]  # one after the trace's end gets no numbers
    out_events = []
    for i, ev in enumerate(events):
        i0 = _index_at(t, ev.t0)
        t_next = events[i + 1].t0 if i + 1 < len(events) else t_end
        peak, steady = peak_and_steady(t, d, ev.t0, t_next)
        item: dict[str, Any] = {
            "name": ev.name,
            "t0": ev.t0,
            "kind": ev.kind,
            "peak_mismatch": peak,
            "steady_mismatch": steady,
        }
        if ev.kind == "fault" and ev.faulty_motor is not None:
            for role, motor in (("faulty", ev.faulty_motor), ("normal", other_motor(ev.faulty_motor))):
                series = irms[motor]
                peak_irms = float(np.max(series[i0:])) if i0 < len(series) else None
                item[role] = {
                    "motor": motor,
                    "peak_irms": peak_irms,
                    "settling_time": settling_time(t, series, ev.t0),
                    "surge_irms": peak_irms - float(series[i0]) if peak_irms is not None else None,
                }
                if role == "normal":
                    duration_s = float(scenario.get("duration_s", t_end))
                    item[role]["chatter_a"] = chatter_a(t, trace[f"m{motor}_iq"], duration_s)
        out_events.append(item)
    out = {"scenario": scenario["name"], "rms_window_s": rms_window_s, "events": out_events}
    after = [f"{ev.name} at {ev.t0:g} s" for ev in every if ev not in events]
    if after:
        out["events_after_end"] = after
    return out


def write(run_dir: str | Path, scenario: dict[str, Any]) -> dict[str, Any]:
    run_dir = Path(run_dir)
    metrics = compute(read_trace(run_dir / "trace.csv"), scenario)
    (run_dir / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n", encoding="utf-8")
    return metrics
