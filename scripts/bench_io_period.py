#!/usr/bin/env python
"""Wall time per io period of the offline two-rate bench, broken down by part (one in-process run).

    .venv/bin/python scripts/bench_io_period.py [--scenario scenarios/paper/e3_fault_early.toml]
        [--controller pi] [--current-loop-hz 20000] [--duration-s 1.0] [--clock cpu|wall]

Each part is timed by a wrapper around its method on the live objects of one `sbw-hil offline` run:
`--clock cpu` (default) the thread's CPU time (`time.thread_time`: on a shared, loaded machine what the part
costs, not how long it waited for a core; the clock read adds about 1 us per call), `--clock wall`
`time.perf_counter` (about 0.2 us per call; a quiet machine only). Parts marked with two spaces are inside
the unmarked one above them in the io period: the ECU's io step holds the sensor read, the FOC, the
detector and the duty frame; the plant's io advance holds the duty reads and the physics step; the
runner's io routes hold the io frames' can.log lines and their receivers' `receive`; "runner send" is
the general `_send` of the CAN-cycle frames sent inside the io loop: the ECUs' status frames, from within
the routes, and the supervisor's). Figures are microseconds per io
period (both motors / both ECUs); TOTAL is the runner's whole io loop, with the wrappers inside it.
Quote a median of several runs.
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


def _timed(totals: collections.Counter, obj, method: str, key: str, clock) -> None:
    inner = getattr(obj, method)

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
    parser.add_argument("--clock", choices=("cpu", "wall"), default="cpu")
    args = parser.parse_args(argv)
    clock = time.thread_time if args.clock == "cpu" else time.perf_counter

    from emulator.cli import main as cli_main
    from emulator.runner.offline import OfflineBench

    totals: collections.Counter = collections.Counter()
    original_run = OfflineBench._run

    def instrumented_run(bench: OfflineBench, *run_args):
        plant = bench.plant
        _timed(totals, bench, "_run_io_periods", "TOTAL io loop", clock)
        _timed(totals, bench, "_route_io", "runner io routes (can.log, receive)", clock)
        _timed(totals, bench, "_send", "  runner send (the other frames)", clock)
        _timed(totals, plant, "io_sample", "plant io sample (sense + encode)", clock)
        _timed(totals, plant.plant, "sense", "  physics sense", clock)
        _timed(totals, plant, "io_advance", "plant io advance", clock)
        _timed(totals, plant, "_consume_duty", "  duty frame read (E2E, decode)", clock)
        _timed(totals, plant.plant, "step", "  physics step", clock)
        for name in ("ecu1", "ecu2"):
            ecu = bench.nodes[name]
            _timed(totals, ecu, "io_step", "ECU io step", clock)
            _timed(totals, ecu, "_read_sensor", "  sense frame read (decode)", clock)
            _timed(totals, ecu.foc, "step", "  FOC + current law + SVPWM", clock)
            if ecu.detector is not None:
                _timed(totals, ecu.detector, "step", "  open-switch detector", clock)
            # FOC, law, SVPWM, detector and the duty frame's payload with its P01 CRC in one compiled call
            # (emulator.nodes.ecu_kernel.ecu_io_exchange), then the frame's bytes and alive counter
            _timed(totals, ecu, "_io_exchange", "  io kernel (FOC, law, detector, duty encode)", clock)
            _timed(totals, ecu, "_sent_duty", "  duty frame (bytes, counter)", clock)
        return original_run(bench, *run_args)

    OfflineBench._run = instrumented_run  # type: ignore[method-assign]
    with tempfile.TemporaryDirectory() as out:
        t0, cpu0 = time.perf_counter(), time.process_time()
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
        wall_s, cpu_s = time.perf_counter() - t0, time.process_time() - cpu0
    n_io = args.duration_s * args.current_loop_hz
    order = [
        "TOTAL io loop",
        "ECU io step",
        "  sense frame read (decode)",
        "  FOC + current law + SVPWM",
        "  open-switch detector",
        "  io kernel (FOC, law, detector, duty encode)",
        "  duty frame (bytes, counter)",
        "plant io advance",
        "  duty frame read (E2E, decode)",
        "  physics step",
        "plant io sample (sense + encode)",
        "  physics sense",
        "runner io routes (can.log, receive)",
        "  runner send (the other frames)",
    ]
    for key in order:
        if key in totals:
            print(f"{key:36s} {totals[key] * 1e6 / n_io:7.1f} us {args.clock} per io period")
    print(
        f"whole run {wall_s:.2f} s wall, {cpu_s:.2f} s CPU for {args.duration_s:g} s simulated "
        f"({args.current_loop_hz:g} Hz io)"
    )


if __name__ == "__main__":
    main()
