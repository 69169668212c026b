"""An independent reading of the metric definitions of docs/contracts.md (plain Python, no emulator.metrics):
used by the tests to recompute metrics.json from trace.csv."""

from __future__ import annotations

import csv
import math


def read_columns(path) -> dict[str, list[float]]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    cols = {name: [] for name in header}
    for row in rows[1:]:
        for name, value in zip(header, row):
            cols[name].append(float(value))
    return cols


def irms(cols, motor: int, tick_s: float, window_s: float = 0.02) -> list[float]:
    n = max(1, round(window_s / tick_s))
    p = [
        (a * a + b * b + c * c) / 3.0
        for a, b, c in zip(cols[f"m{motor}_ia"], cols[f"m{motor}_ib"], cols[f"m{motor}_ic"])
    ]
    out = []
    for k in range(len(p)):
        part = p[max(0, k - n + 1) : k + 1]
        out.append(math.sqrt(sum(part) / len(part)))
    return out


def event_times(scenario: dict) -> list[tuple[float, int | None]]:
    """(t0, faulty motor or None), simultaneous merged, sorted."""
    times: dict[float, int | None] = {}
    for entry in scenario.get("load", []):
        times.setdefault(round(entry["t"], 9), None)
    for fault in scenario.get("faults", []):
        if fault["kind"] == "gate_open":
            times[round(fault["t"], 9)] = int(fault["motor"])
    return sorted(times.items())


def recompute(cols, scenario: dict) -> list[dict]:
    tick = scenario["tick_s"]
    t = cols["t"]
    r = {m: irms(cols, m, tick) for m in (1, 2)}
    d = [a - b for a, b in zip(r[1], r[2])]
    evs = event_times(scenario)
    end = t[-1] + tick
    out = []
    for i, (t0, motor) in enumerate(evs):
        win = [x for tt, x in zip(t, d) if t0 - 1e-9 <= tt <= t0 + 0.2 + 1e-9]
        peak = max(win, key=abs)
        t_next = evs[i + 1][0] if i + 1 < len(evs) else end
        steady_part = [x for tt, x in zip(t, d) if t_next - 0.05 - 1e-9 <= tt < t_next - 1e-9]
        item = {
            "t0": t0,
            "peak_mismatch": peak,
            "steady_mismatch": math.sqrt(sum(x * x for x in steady_part) / len(steady_part)),
        }
        if motor is not None:
            for role, m in (("faulty", motor), ("normal", 3 - motor)):
                series = r[m]
                idx = [k for k, tt in enumerate(t) if tt >= t0 - 1e-9]
                tail_n = max(1, math.ceil(0.1 * len(series)))
                final = sum(series[-tail_n:]) / tail_n
                band = max(0.05 * abs(final - series[idx[0]]), 0.05)
                outside = [k for k in idx if abs(series[k] - final) > band]
                if not outside:
                    settle = 0.0
                elif outside[-1] >= len(series) - 1:
                    settle = None
                else:
                    settle = t[outside[-1] + 1] - t0
                item[role] = {"peak_irms": max(series[k] for k in idx), "settling_time": settle}
        out.append(item)
    return out
