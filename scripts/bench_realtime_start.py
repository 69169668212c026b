#!/usr/bin/env python3
"""Realtime across processes: how often the start's slew costs a healthy motor.

    scripts/bench_realtime_start.py [--runs 12] [--duration 0.4] [--out runs/realtime_start]

Runs the first `--duration` s of scenarios/realtime_60s.toml (the 720 deg step, where the motors turn at
up to 174 rad/s) `--runs` times as six node processes on udp_multicast inside scripts/netns-run, exactly as
`scripts/bench_realtime.py` does, and reports per run what the plant and the supervisor saw: gate-driver
overcurrent trips, the supervisor's mode changes (a motor isolated, with its tick), the duty watchdog's
trips and the ticks whose command age was above one (a duty the plant had to hold). No motor is faulted in
this scenario, so every isolation is a false one: the bench's transport was late, not an inverter. A
60 s run that "completed" may still have lost a motor this way in its first 50 ms. Writes
OUT/start_report.json.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from bench_realtime import REPO, run_realtime

SCENARIO = REPO / "scenarios" / "realtime_60s.toml"


def start_of(run_dir: Path) -> dict:
    """What one short realtime run's plant and supervisor saw (nodes.json)."""
    nodes = {n["name"]: n for n in json.loads((run_dir / "nodes.json").read_text())}
    plant, supervisor = nodes["plant"], nodes["supervisor"]
    return {
        "overcurrent_trips": len(plant.get("overcurrent_trips") or []),
        "mode_changes": supervisor.get("mode_changes") or [],
        "faulty_motor": supervisor.get("faulty_motor"),
        "watchdog_trips": plant.get("watchdog_trips") or {},
        "command_age_over_1": (plant.get("command_age_ticks") or {}).get("over_1"),
        "end_reason": plant.get("end_reason"),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=12)
    ap.add_argument("--duration", type=float, default=0.4, help="simulated s of each run")
    ap.add_argument("--out", type=Path, default=REPO / "runs" / "realtime_start")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    if args.runs < 1 or not args.duration > 0:
        ap.error("--runs must be >= 1 and --duration > 0")
    runs = []
    for i in range(1, args.runs + 1):
        run_dir = args.out / f"start-{i}"
        run_realtime(SCENARIO, args.duration, run_dir)
        runs.append(start_of(run_dir))
        r = runs[-1]
        print(f"run {i}: trips {r['overcurrent_trips']}, mode changes {r['mode_changes']}, command age > 1 in "
              f"{r['command_age_over_1']} ticks, watchdog trips {r['watchdog_trips']}", flush=True)  # fmt: skip
    isolated = sum(bool(r["mode_changes"]) for r in runs)
    summary = {"runs": runs, "runs_with_an_isolation": isolated, "duration_s": args.duration}
    (args.out / "start_report.json").write_text(json.dumps(summary, indent=1), encoding="utf-8")
    print(f"{isolated} of {len(runs)} runs isolated a healthy motor in their first {args.duration:g} s "
          f"({sum(r['overcurrent_trips'] > 0 for r in runs)} with a gate-driver trip)")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
