#!/usr/bin/env python3
"""Benchmark of the whole bench: offline speed, node start-up, lockstep ticks per wall second, CPU per node.

    .venv/bin/python scripts/bench_bench.py [--scenario scenarios/demo.toml] [--repeats 3] [--profile]
        [--current-loop-hz HZ] [--long-s 10] [--offline-only]

1. offline: simulated seconds per wall second of `sbw-hil offline` as a whole process (start-up included),
   and in steady state: (10 s - 0.01 s) of simulated time over (wall of the 10 s run - wall of the 0.01 s
   run), with the wall of the 0.01 s run (the start-up); targets >= 20x and <= 0.8 s on the single-rate
   bench (`--current-loop-hz 1000`, the default here; parts 1-3 use it); `--current-loop-hz 20000` runs
   the two-rate bench (the scenarios' own default) (`ecu.current_loop_hz`; target >= 1x, goal 5x),
   `--long-s 2` a 2 s long run instead of 10 s, `--offline-only` stops after the offline figures;
   then the start-up of each node process (`sbw-hil node NAME --announce-ready`: process start to
   `ready`, imports, DBC, logic and the open bus included; target <= 0.8 s);
2. lockstep on python-can's virtual bus (every node a thread of one process): ticks per wall second of
   the plant's tick loop (handshake excluded) and of the whole run;
3. CPU per tick of every node thread (time.thread_time), and the frames each node's bus delivered per tick
   (every node takes only what it consumes: receive filters before the copy);
4. --profile: cProfile of one lockstep run, the 25 most expensive functions by own time;
5. the two-rate bench in lockstep on `local` (`--two-rate-hz`, default 20 kHz; `--two-rate-only` runs
   this part alone; `--lockstep-only` runs parts 2, 3 and 5): simulated s per wall s of the plant's loop (nodes.json `io_link.realtime_factor`,
   target >= 0.3) on `--two-rate-scenario` for `--two-rate-duration` s, and the CPU per io period of each
   node thread.
Medians of `--repeats` runs.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LOCKSTEP_TARGETS = {"virtual": 1000, "local": 5000}  # ticks per wall s in the tick loop
TWO_RATE_TARGET = 0.3  # simulated s per wall s of two-rate lockstep on `local`
sys.path.insert(0, str(REPO))


def offline_speed(scenario: Path, repeats: int, overrides: tuple[str, ...] = ()) -> tuple[float, float]:
    from emulator import scenario as scenario_mod

    duration = scenario_mod.load(scenario).duration_s
    wall = offline_wall(scenario, duration, repeats, overrides)
    return duration / wall, wall


def offline_wall(
    scenario: Path,
    duration_s: float,
    repeats: int,
    overrides: tuple[str, ...] = (),
    env: dict[str, str] | None = None,
) -> float:
    """Median wall time of `sbw-hil offline SCENARIO --set duration_s=D [--set OVERRIDE...]` as a whole
    process (`env`: the child's environment, None = this one's)."""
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
                    "--set",
                    f"duration_s={duration_s}",
                    *(arg for item in overrides for arg in ("--set", item)),
                ],
                check=True,
                cwd=REPO,
                env=env,
            )
            walls.append(time.perf_counter() - t0)
    return statistics.median(walls)


def node_startup(scenario: Path, name: str, repeats: int) -> float:
    """Median wall time from starting `sbw-hil node NAME` to its `ready` line (its bus is open)."""
    from emulator.runner.busspec import BusSpec
    from emulator.runner.processes import node_command

    walls = []
    for i in range(repeats):
        with tempfile.TemporaryDirectory() as out:
            cmd = node_command(name, scenario, BusSpec("virtual", f"startup-{name}-{i}"), False, Path(out))
            t0 = time.perf_counter()
            proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, text=True)
            line = proc.stdout.readline().strip()
            walls.append(time.perf_counter() - t0)
            proc.kill()
            proc.wait()
            if line != "ready":
                raise SystemExit(f"bench_bench: node {name} did not start (said {line!r})")
    return statistics.median(walls)


def lockstep_run(
    scenario: Path, channel: str, interface: str = "virtual", overrides: list[str] | None = None
):
    from emulator import scenario as scenario_mod
    from emulator.runner.busspec import BusSpec
    from emulator.runner.threads import run_threads

    scen = scenario_mod.load(scenario, overrides)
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
    parser.add_argument(
        "--current-loop-hz",
        type=float,
        default=1000.0,
        help="current loop of the offline and single-rate lockstep parts (default 1000: the single-rate "
        "bench, what the >= 20x and ticks/s targets are for; 20000 = the default two-rate bench, target >= 1x)",
    )
    parser.add_argument("--long-s", type=float, default=10.0, help="simulated s of the long offline run")
    parser.add_argument("--offline-only", action="store_true", help="only the offline figures")
    parser.add_argument(
        "--two-rate-hz", type=float, default=20000.0, help="current loop of the lockstep case"
    )
    parser.add_argument(
        "--two-rate-scenario", type=Path, default=REPO / "scenarios/paper/e3_fault_early.toml"
    )
    parser.add_argument("--two-rate-duration", type=float, default=0.3)
    parser.add_argument("--two-rate-only", action="store_true", help="only the two-rate lockstep case")
    parser.add_argument(
        "--lockstep-only", action="store_true", help="only the lockstep parts (no offline, no start-up)"
    )
    args = parser.parse_args()
    if args.two_rate_only:
        print(json.dumps({"two_rate_local_sim_s_per_wall_s": two_rate_speed(args)}))
        return 0

    overrides = (f"ecu.current_loop_hz={args.current_loop_hz:g}",)
    if args.lockstep_only:
        results = lockstep_speeds(args, overrides)
        two_rate = two_rate_speed(args)
        print(
            json.dumps(
                {
                    **{f"lockstep_{i}_ticks_per_s": r[0] for i, r in results.items()},
                    **{f"lockstep_{i}_ticks_per_s_whole": r[1] for i, r in results.items()},
                    "two_rate_local_sim_s_per_wall_s": two_rate,
                }
            )
        )
        return 0
    single_rate = args.current_loop_hz == 1000.0
    label = f" [{overrides[0]}]"
    speed, wall = offline_speed(args.scenario, args.repeats, overrides)
    print(
        f"offline{label} (whole process): {speed:.2f} simulated s per wall s ({wall:.2f} s wall, "
        f"median of {args.repeats})"
    )
    long_s = args.long_s
    # the steady-state pair runs both on the compiled kernels: a 0.01 s run left to itself takes the
    # plain-Python ones (emulator/kernel_choice.py), and numba's start-up (~0.4 s) would then count as
    # the long run's simulation instead of cancelling out
    compiled = {**os.environ, "SBW_PHYSICS_JIT": "1"}
    short = offline_wall(args.scenario, 0.01, args.repeats, overrides)
    short_compiled, long = (
        offline_wall(args.scenario, 0.01, args.repeats, overrides, compiled),
        offline_wall(args.scenario, long_s, args.repeats, overrides, compiled),
    )
    steady = (long_s - 0.01) / (long - short_compiled)
    print(
        f"offline{label} steady state: {steady:.2f} simulated s per wall s (({long_s:g} - 0.01) s / "
        f"({long:.2f} - {short_compiled:.2f}) s wall, both compiled; target >= {20 if single_rate else 1}); "
        f"0.01 s scenario {short:.2f} s wall as the command chooses its kernels (target <= 0.8 s); "
        f"medians of {args.repeats}"
    )
    if args.offline_only:
        return 0
    startup = {
        name: node_startup(args.scenario, name, args.repeats)
        for name in ("recorder", "ecu1", "supervisor", "injector", "plant")
    }
    print(
        "node process start-up to ready (target <= 0.8 s): "
        + ", ".join(f"{name} {t:.2f} s" for name, t in startup.items())
    )

    results = lockstep_speeds(args, overrides)
    two_rate = two_rate_speed(args)
    if args.profile:
        import cProfile
        import pstats

        prof = cProfile.Profile()
        prof.enable()
        lockstep_run(args.scenario, "bench-bench-profile", overrides=list(overrides))
        prof.disable()
        pstats.Stats(prof).sort_stats("tottime").print_stats(25)
    print(
        json.dumps(
            {
                "offline_sim_s_per_wall_s": speed,
                "offline_steady_sim_s_per_wall_s": steady,
                "offline_0.01s_wall_s": short,
                "node_startup_s": startup,
                **{f"lockstep_{i}_ticks_per_s": r[0] for i, r in results.items()},
                **{f"lockstep_{i}_ticks_per_s_whole": r[1] for i, r in results.items()},
                "two_rate_local_sim_s_per_wall_s": two_rate,
            }
        )
    )
    return 0


def lockstep_speeds(args, overrides: tuple[str, ...]) -> dict[str, tuple[float, float]]:
    """Lockstep on `virtual` and `local` (every node a thread): ticks per wall s of the plant's tick loop
    and of the whole run, medians of `--repeats`, printed with the CPU per tick of each node thread."""
    results = {}
    for interface in ("virtual", "local"):
        runs = [
            lockstep_run(args.scenario, f"bench-bench-{i}", interface, list(overrides))
            for i in range(args.repeats)
        ]
        scen = runs[0][0]
        n = scen.n_ticks
        loop = statistics.median(r[1]["plant"]["loop_wall_s"] for r in runs)
        whole = statistics.median(r[2] for r in runs)
        results[interface] = (n / loop, n / whole)
        target = LOCKSTEP_TARGETS[interface]
        print(
            f"lockstep, {interface} bus: {n / loop:.0f} ticks per wall s in the tick loop (target >= {target}), "
            f"{n / whole:.0f} including start-up ({whole:.2f} s wall, median of {args.repeats})"
        )
        nodes = runs[len(runs) // 2][1]
        print_cpu(nodes, n, interface)
    return results


def two_rate_speed(args) -> float:
    """Two-rate lockstep on `local`: the median simulated s per wall s of the plant's loop, printed with the
    CPU per io period of each node thread of the median run."""
    hz = args.two_rate_hz
    overrides = ["controller=pi", f"duration_s={args.two_rate_duration}", f"ecu.current_loop_hz={hz:g}"]
    runs = [
        lockstep_run(args.two_rate_scenario, f"bench-two-rate-{i}", "local", overrides)
        for i in range(args.repeats)
    ]
    factors = sorted((r[1]["plant"]["io_link"]["realtime_factor"], i) for i, r in enumerate(runs))
    factor, median_index = factors[len(factors) // 2]
    nodes = runs[median_index][1]
    n_io = nodes["plant"]["io_link"]["io_periods"]
    print(
        f"two-rate lockstep, local bus, current loop {hz:g} Hz: {factor:.3f} simulated s per wall s in the "
        f"plant's loop (target >= {TWO_RATE_TARGET}; {args.two_rate_duration:g} s of "
        f"{args.two_rate_scenario.name}, PI; median of {args.repeats}: "
        + ", ".join(f"{f:.3f}" for f, _ in factors)
        + ")"
    )
    for name in ("plant", "ecu1", "ecu2", "supervisor", "injector"):
        print(f"    {name:10s} {1e6 * nodes[name].get('cpu_s', 0.0) / n_io:7.1f} us CPU per io period")
    print(f"    bench threads' CPU (median run): {nodes['plant'].get('lockstep_cpu')}")
    return factor


def print_cpu(nodes: dict, n: int, interface: str) -> None:
    print(f"  CPU per tick of each node thread ({interface}, median run):")
    total = 0.0
    for name in ("plant", "ecu1", "ecu2", "supervisor", "injector"):
        rec = nodes[name]
        total += rec.get("cpu_s", 0.0)
        print(
            f"    {name:10s} {1e6 * rec.get('cpu_s', 0.0) / n:7.1f} us/tick, "
            f"{rec.get('frames_sent', 0) / n:.2f} frames/tick sent, "
            f"{rec.get('frames_received', 0) / n:.2f} frames/tick received"
        )
    print(f"    all nodes  {1e6 * total / n:7.1f} us/tick (the recorder not included: it takes every frame)")


if __name__ == "__main__":
    sys.exit(main())
