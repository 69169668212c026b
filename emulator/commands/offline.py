"""`sbw-hil offline`: the same nodes, the same tick order and DBC encode/decode, no bus."""

from __future__ import annotations

import sys
import time

from emulator.commands._common import add_scenario_arguments, load_scenario, run_dir_for, write_nodes


def add_arguments(parser) -> None:
    add_scenario_arguments(parser)
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary")


def run(args) -> int:
    from emulator.report import write_report
    from emulator.runner.offline import OfflineBench
    from emulator.runner.records import offline_records

    scen = load_scenario(args.scenario, args.overrides)
    out = run_dir_for(args, scen)
    start = time.time()
    bench = OfflineBench(scen, out)
    bench.run(progress=not args.quiet and sys.stderr.isatty())
    end = time.time()
    write_nodes(out, [record.as_json() for record in offline_records(bench, start, end)])
    write_report(out, figures=not args.no_figures)
    if not args.quiet:
        print(f"run directory: {out}")
    return 0
