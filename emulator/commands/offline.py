"""`sbw-hil offline`: the same nodes, the same tick order and DBC encode/decode, no bus."""

from __future__ import annotations

import time

from emulator.commands._common import (
    add_scenario_arguments,
    finish_bench_run,
    load_scenario,
    run_dir_for,
    warn_events_after_end,
)


def add_arguments(parser) -> None:
    add_scenario_arguments(parser)
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument("--quiet", action="store_true", help="no progress, no summary")


def run(args) -> int:
    """Exit status as for `sbw-hil run`: 0 complete, 1 incomplete (divergence), 130/143 after a signal."""
    from emulator import figure_process

    # first: its matplotlib import overlaps everything below
    with figure_process.started(not args.no_figures) as figures:
        return _run(args, figures)


def _run(args, figures) -> int:
    from emulator.nodes.canlog import skip_mf4_support

    skip_mf4_support([])  # an offline run writes no MF4: keep asammdf's import out of this process
    scen = load_scenario(args.scenario, args.overrides)
    if getattr(args, "own_process", False):  # set by emulator.cli.main
        from emulator.kernel_choice import choose_for_run

        choose_for_run(scen)  # before the kernels' import, which OfflineBench's set-up does
    from emulator.runner.interrupt import catch_signals
    from emulator.runner.offline import OfflineBench
    from emulator.runner.records import offline_records

    warn_events_after_end(scen)
    out = run_dir_for(args, scen)
    with catch_signals() as interrupt:
        start = time.time()
        bench = OfflineBench(scen, out)
        bench.run(progress=not args.quiet, interrupt=interrupt)
        records = [record.as_json() for record in offline_records(bench, start, time.time())]
        return finish_bench_run(args, out, records, scen, interrupt, figures, proto=bench.proto)
