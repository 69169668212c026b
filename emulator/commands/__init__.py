"""One module per `sbw-hil` subcommand (the cantools layout).

Each module defines ``add_arguments(parser)`` and ``run(args) -> int``; the one-line help of every
command is in ``COMMANDS`` below.
Modules are imported only when their command runs, so that start-up stays fast (no scipy, no
matplotlib unless the command needs them).
"""

#: command name -> (module name, one-line help). Order is the order of `sbw-hil --help`.
COMMANDS: dict[str, tuple[str, str]] = {
    "run": ("run", "run every node of a scenario on a bus and write a run directory"),
    "node": ("node", "run one node in the foreground (plant, ecu1, ecu2, supervisor, injector, recorder)"),
    "offline": ("offline", "run a scenario with no bus (same nodes, same tick order): the fast path"),
    "report": ("report", "(re)compute metrics, figures and report.md for a run directory"),
    "paper": ("paper", "run the paper's four experiments (Tables 2-5) and write one report"),
    "campaign": ("campaign", "run a grid of scenario variants x seeds on Dask, resumable, one results table"),
    "tune": ("tune", "SADE tuning of the STSMC gains on closed-loop fault runs (or --open-loop)"),
    "dbc": ("dbc", "print the message schedule and the bus load it makes"),
}
