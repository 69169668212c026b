#!/usr/bin/env python
"""Wall time per io period of the offline two-rate bench, broken down by part (one in-process run).

    .venv/bin/python scripts/bench_io_period.py [--scenario scenarios/paper/e3_fault_early.toml]
        [--controller pi] [--current-loop-hz 20000] [--duration-s 1.0]

Each part is timed by a `time.perf_counter` wrapper around its method on the live objects of one
`sbw-hil offline` run (the wrappers add about 0.2 us per call; parts marked with two spaces are inside
the unmarked one above them in the io period: the ECU's io step holds the sensor read, the FOC, the
detector and the duty frame; the plant's io advance holds the duty reads and the physics step; the
runner's send holds the can.log line and every receiver's `receive`). Figures are microseconds per io
period (both motors / both ECUs); TOTAL is the runner's whole io loop. Wall time: run it on a quiet
machine, and quote a median of several runs.
"""

from __future__ import annotations

import argparse
import collections
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def _timed(totals: collections.Counter, obj, method: str, key: str) -> None:
    inner = getattr(obj, method)
    clock = time.perf_counter

    def wrapper(*args, **kwargs):
        t0 = clock()
        try:
            return inner(*args, **kwargs)
        finally:
            totals[key] += clock() - t0

    setattr(obj, method, wrapper)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", type=Path, default=REPO / "scenarios/paper/e3_fault_early.toml")
    parser.add_argument("--controller", default="pi")
    parser.add_argument("--current-loop-hz", type=float, default=20000.0)
    parser.add_argument("--duration-s", type=float, default=1.0)
    args = parser.parse_args(argv)

    from emulator.cli import main as cli_main
    from emulator.runner.offline import OfflineBench

    totals: collections.Counter = collections.Counter()
    original_run = OfflineBench._run

    def instrumented_run(bench: OfflineBench, *run_args):
        plant = bench.plant
        _timed(totals, bench, "_run_io_periods", "TOTAL io loop")
        _timed(totals, bench, "_send", "runner send (can.log, receive)")
        _timed(totals, plant, "io_sample", "plant io sample (sense + encode)")
        _timed(totals, plant.plant, "sense", "  physics sense")
        _timed(totals, plant, "io_advance", "plant io advance")
        _timed(totals, plant, "_consume_duty", "  duty frame read (E2E, decode)")
        _timed(totals, plant.plant, "step", "  physics step")
        for name in ("ecu1", "ecu2"):
            ecu = bench.nodes[name]
            _timed(totals, ecu, "io_step", "ECU io step")
            _timed(totals, ecu, "_read_sensor", "  sense frame read (decode)")
            _timed(totals, ecu.foc, "step", "  FOC + current law + SVPWM")
            if ecu.detector is not None:
                _timed(totals, ecu.detector, "step", "  open-switch detector")
            _timed(totals, ecu, "_duty_frame", "  duty frame (encode, E2E)")
        return original_run(bench, *run_args)

    OfflineBench._run = instrumented_run  # type: ignore[method-assign]
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        cli_main(
            [
                "offline",
                str(args.scenario),
                "--out",
                out,
                "--quiet",
                "--no-figures",
                "--set",
                f"controller={args.controller}",
                "--set",
                f"ecu.current_loop_hz={args.current_loop_hz:g}",
                "--set",
                f"duration_s={args.duration_s}",
            ]
        )
        wall_s = time.perf_counter() - t0
    n_io = args.duration_s * args.current_loop_hz
    order = [
        "TOTAL io loop",
        "ECU io step",
        "  sense frame read (decode)",
        "  FOC + current law + SVPWM",
        "  open-switch detector",
        "  duty frame (encode, E2E)",
        "plant io advance",
        "  duty frame read (E2E, decode)",
        "  physics step",
        "plant io sample (sense + encode)",
        "  physics sense",
        "runner send (can.log, receive)",
    ]
    for key in order:
        if key in totals:
            print(f"{key:36s} {totals[key] * 1e6 / n_io:7.1f} us per io period")
    print(
        f"whole run {wall_s:.2f} s wall for {args.duration_s:g} s simulated ({args.current_loop_hz:g} Hz io)"
    )


if __name__ == "__main__":
    main()
