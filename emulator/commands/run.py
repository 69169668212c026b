"""`sbw-hil run`: every node of a scenario on a bus, one run directory."""

from __future__ import annotations

import sys
from pathlib import Path

from emulator.commands._common import (
    add_bus_arguments,
    add_scenario_arguments,
    bus_layout,
    finish_bench_run,
    finish_run,
    load_scenario,
    log_paths,
    run_dir_for,
    warn_events_after_end,
)
from emulator.errors import UsageError
from emulator.outcome import RunOutcome, reproducibility_note


def add_arguments(parser) -> None:
    add_scenario_arguments(parser)
    add_bus_arguments(parser)
    parser.add_argument("--clock", choices=("lockstep", "realtime"), help="override the scenario's clock")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument("--quiet", action="store_true", help="no progress, no summary")


def run(args) -> int:
    """Exit status 0 for a complete run; 1 for an incomplete one (divergence, a node that died), 130/143
    after SIGINT/SIGTERM; the run directory is written in every case."""
    from emulator.nodes.canlog import skip_mf4_support

    skip_mf4_support(args.logs)
    from emulator.runner import processes

    scen = load_scenario(args.scenario, args.overrides, args.clock)
    spec, io_spec = bus_layout(args)
    if spec.multiprocess:  # the node fork server imports while this process does the set-up below
        processes.prestart_fork_server()
    elif getattr(args, "own_process", False) and scen.clock == "lockstep":
        # the node threads run here; not in realtime, whose io-rate calibration times the compiled kernels
        from emulator.kernel_choice import choose_for_run

        choose_for_run(scen)  # before the threads' set-up imports the kernels
    from emulator import figure_process

    # its matplotlib import overlaps the run; not beside a realtime run, whose deadlines want the CPUs
    with figure_process.started(not args.no_figures and scen.clock != "realtime") as figures:
        return _run(args, scen, spec, io_spec, figures)


def _run(args, scen, spec, io_spec, figures) -> int:
    from emulator.runner import processes, threads
    from emulator.runner.interrupt import catch_signals

    io_rate = None
    if scen.clock == "realtime" and scen.io_per_tick > 1:
        scen, io_rate = _realtime_io_rate(args, scen)
    log_paths(args, Path("."))  # a bad --log ends here, before the run directory is made
    warn_events_after_end(scen)
    out = run_dir_for(args, scen)
    logs = tuple(log_paths(args, out))
    realtime = scen.clock == "realtime"
    runner = processes.run_processes if spec.multiprocess else threads.run_threads
    with catch_signals() as interrupt:
        try:
            records = [
                r.as_json()
                for r in runner(
                    scen,
                    spec,
                    realtime,
                    out,
                    progress=not args.quiet,
                    interrupt=interrupt,
                    io_bus=io_spec,
                    logs=logs,
                )
            ]
        except UsageError as exc:  # the bench could not start: the directory says so too
            failed = RunOutcome.incomplete(str(exc), 2)
            finish_run(out, [], failed, figures=False, quiet=True, announce=False)
            raise
        if io_rate is not None:
            for record in records:
                if record["name"] == "plant":
                    record["io_link"] = {**record.get("io_link", {}), **io_rate.as_dict()}
        note = reproducibility_note(records)
        if note:
            print(f"sbw-hil: warning: {note}", file=sys.stderr)
        return finish_bench_run(args, out, records, scen, interrupt, figures)


def _realtime_io_rate(args, scen):
    """A realtime two-rate run: the io rate this machine holds (`emulator.runner.io_rate`), said on stderr
    when it is lower than asked; the scenario of the run at that rate."""
    import sys

    from emulator.runner.io_rate import choose_io_rate

    choice = choose_io_rate(scen)
    if not choice.reduced:
        return scen, choice
    sys.stderr.write(choice.line() + "\n")
    overrides = [*args.overrides, f"ecu.current_loop_hz={choice.chosen_hz:g}"]
    return load_scenario(args.scenario, overrides, args.clock), choice
