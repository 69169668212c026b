"""`sbw-hil run`: every node of a scenario on a bus, one run directory."""

from __future__ import annotations

import sys
from pathlib import Path

from emulator.commands._common import (
    add_bus_arguments,
    add_scenario_arguments,
    bus_layout,
    load_scenario,
    log_paths,
    run_dir_for,
    write_nodes,
)


def add_arguments(parser) -> None:
    add_scenario_arguments(parser)
    add_bus_arguments(parser)
    parser.add_argument("--clock", choices=("lockstep", "realtime"), help="override the scenario's clock")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary")


def run(args) -> int:
    from emulator.nodes.canlog import skip_mf4_support

    skip_mf4_support(args.logs)
    from emulator.report import write_report
    from emulator.runner import processes, threads

    scen = load_scenario(args.scenario, args.overrides, args.clock)
    spec, io_spec = bus_layout(args)
    log_paths(args, Path("."))  # a bad --log ends here, before the run directory is made
    out = run_dir_for(args, scen)
    logs = tuple(log_paths(args, out))
    realtime = scen.clock == "realtime"
    progress = not args.quiet and sys.stderr.isatty()
    runner = processes.run_processes if spec.multiprocess else threads.run_threads
    records = runner(scen, spec, realtime, out, progress=progress, io_bus=io_spec, logs=logs)
    write_nodes(out, [r.as_json() for r in records])
    write_report(out, figures=not args.no_figures)
    bad = [r for r in records if r.exit_status not in (0, None) and not r.killed_on_purpose]
    if not args.quiet:
        print(f"run directory: {out}")
        for r in bad:
            print(f"node {r.name} ended with status {r.exit_status}", file=sys.stderr)
    return 1 if bad else 0
