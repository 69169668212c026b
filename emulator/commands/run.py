"""`sbw-hil run`: every node of a scenario on a bus, one run directory."""

from __future__ import annotations

import sys

from emulator.commands._common import add_scenario_arguments, load_scenario, run_dir_for, write_nodes


def add_arguments(parser) -> None:
    add_scenario_arguments(parser)
    parser.add_argument(
        "--bus",
        metavar="SPEC",
        help="virtual[:CHANNEL], socketcan:IFACE, udp_multicast:GROUP or interface:channel",
    )
    parser.add_argument("--clock", choices=("lockstep", "realtime"), help="override the scenario's clock")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary")


def run(args) -> int:
    from emulator.report import write_report
    from emulator.runner import busspec, processes, threads

    scen = load_scenario(args.scenario, args.overrides, args.clock)
    spec = busspec.parse(args.bus)
    out = run_dir_for(args, scen)
    realtime = scen.clock == "realtime"
    progress = not args.quiet and sys.stderr.isatty()
    runner = processes.run_processes if spec.multiprocess else threads.run_threads
    records = runner(scen, spec, realtime, out, progress=progress)
    write_nodes(out, [r.as_json() for r in records])
    write_report(out, figures=not args.no_figures)
    bad = [r for r in records if r.exit_status not in (0, None) and not r.killed_on_purpose]
    if not args.quiet:
        print(f"run directory: {out}")
        for r in bad:
            print(f"node {r.name} ended with status {r.exit_status}", file=sys.stderr)
    return 1 if bad else 0
