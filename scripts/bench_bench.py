#!/usr/bin/env python3
"""Benchmark of the whole bench (issue 5): offline speed, lockstep ticks per wall second, CPU per node.

    .venv/bin/python scripts/bench_bench.py [--scenario scenarios/demo.toml] [--repeats 3] [--profile]

1. offline: simulated seconds per wall second of `sbw-hil offline` as a whole process (start-up included);
2. lockstep on python-can's virtual bus (every node a thread of one process): ticks per wall second of
   the plant's tick loop (handshake excluded) and of the whole run;
3. CPU per tick of every node thread (time.thread_time), and frames x receivers per tick;
4. --profile: cProfile of one lockstep run, the 25 most expensive functions by own time.
Medians of `--repeats` runs.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def offline_speed(scenario: Path, repeats: int) -> tuple[float, float]:
    from emulator import scenario as scenario_mod

    duration = scenario_mod.load(scenario).duration_s
    walls = []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "emulator",
                    "offline",
                    str(scenario),
                    "--out",
                    out,
                    "--quiet",
                    "--no-figures",
                ],
                check=True,
                cwd=REPO,
            )
            walls.append(time.perf_counter() - t0)
    wall = statistics.median(walls)
    return duration / wall, wall


def lockstep_run(scenario: Path, channel: str, interface: str = "virtual"):
    from emulator import scenario as scenario_mod
    from emulator.runner.busspec import BusSpec
    from emulator.runner.threads import run_threads

    scen = scenario_mod.load(scenario)
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        records = run_threads(scen, BusSpec(interface, channel), False, Path(out))
        wall = time.perf_counter() - t0
    return scen, {r.name: r.as_json() for r in records}, wall


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=REPO / "scenarios" / "demo.toml")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--profile", action="store_true")
    args = parser.parse_args()

    speed, wall = offline_speed(args.scenario, args.repeats)
    print(
        f"offline (whole process): {speed:.2f} simulated s per wall s ({wall:.2f} s wall, median of {args.repeats})"
    )

    results = {}
    for interface in ("virtual", "local"):
        runs = [lockstep_run(args.scenario, f"bench-bench-{i}", interface) for i in range(args.repeats)]
        scen = runs[0][0]
        n = scen.n_ticks
        loop = statistics.median(r[1]["plant"]["loop_wall_s"] for r in runs)
        whole = statistics.median(r[2] for r in runs)
        results[interface] = (n / loop, n / whole)
        print(
            f"lockstep, {interface} bus: {n / loop:.0f} ticks per wall s in the tick loop, "
            f"{n / whole:.0f} including start-up ({whole:.2f} s wall, median of {args.repeats})"
        )
        nodes = runs[len(runs) // 2][1]
        print_cpu(nodes, n, interface)
    if args.profile:
        import cProfile
        import pstats

        prof = cProfile.Profile()
        prof.enable()
        lockstep_run(args.scenario, "bench-bench-profile")
        prof.disable()
        pstats.Stats(prof).sort_stats("tottime").print_stats(25)
    print(
        json.dumps(
            {
                "offline_sim_s_per_wall_s": speed,
                **{f"lockstep_{i}_ticks_per_s": r[0] for i, r in results.items()},
                **{f"lockstep_{i}_ticks_per_s_whole": r[1] for i, r in results.items()},
            }
        )
    )
    return 0


def print_cpu(nodes: dict, n: int, interface: str) -> None:
    print(f"  CPU per tick of each node thread ({interface}, median run):")
    frames_per_tick = 0.0
    for name in ("plant", "ecu1", "ecu2", "supervisor", "injector"):
        rec = nodes[name]
        frames_per_tick += rec.get("frames_sent", 0) / n
        print(
            f"    {name:10s} {1e6 * rec.get('cpu_s', 0.0) / n:7.1f} us/tick, {rec.get('frames_sent', 0) / n:.2f} frames/tick sent"
        )
    receivers = 5  # every frame goes into the queue of each of the other 5 buses (recorder included)
    print(
        f"  frames x receivers per tick: {frames_per_tick:.1f} x {receivers} = {frames_per_tick * receivers:.0f} "
        + ("deep copies" if interface == "virtual" else "queue puts of one shared frame")
    )


if __name__ == "__main__":
    sys.exit(main())
