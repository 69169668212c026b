"""`sbw-hil paper`: the paper's four experiments (Tables 2-5) with every variant and seed, one report."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from emulator.commands._common import add_overrides_argument
from emulator.errors import UsageError


def add_arguments(parser) -> None:
    parser.add_argument("--out", metavar="DIR", help="output directory (default runs/paper-<time>)")
    parser.add_argument(
        "--bus",
        metavar="SPEC",
        default="virtual",
        help="bus of the bench runs (default virtual: threads, a channel per run)",
    )
    parser.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    parser.add_argument(
        "--seeds", type=int, default=5, metavar="N", help="seeds 1..N (default 5; >= 5 for results)"
    )
    parser.add_argument("--offline", action="store_true", help="run offline (no bus); the report says so")
    parser.add_argument(
        "--smoke", action="store_true", help="one seed, shortened durations (a check, not a result)"
    )
    parser.add_argument(
        "--jobs",
        type=int,
        default=2,
        metavar="N",
        help="worker processes of the local Dask cluster the runs go to (default 2)",
    )
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on an existing Dask scheduler (tcp://HOST:PORT) instead of a local cluster",
    )
    add_overrides_argument(
        parser,
        "scenario override for every run, before each case's own (e.g. ecu.current_loop_hz=1000, the single-rate bench)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args) -> int:
    from emulator.paper.pipeline import run_paper
    from emulator.paper.runs import BenchChoice
    from emulator.runner import busspec

    if args.seeds < 1:
        raise UsageError(f"--seeds must be >= 1, got {args.seeds}")
    if args.jobs < 1:
        raise UsageError(f"--jobs must be >= 1, got {args.jobs}")
    if args.offline:
        choice = BenchChoice(mode="offline", bus=None, clock="lockstep", overrides=tuple(args.overrides))
    else:
        busspec.parse(args.bus)  # a bad SPEC: one line, exit 2
        choice = BenchChoice(mode="bus", bus=args.bus, clock=args.clock, overrides=tuple(args.overrides))
    out = Path(args.out) if args.out else Path("runs") / f"paper-{time.strftime('%Y%m%d-%H%M%S')}"
    path = run_paper(
        out,
        choice,
        n_seeds=args.seeds,
        smoke=args.smoke,
        jobs=args.jobs,
        progress=not args.quiet and sys.stderr.isatty(),
        scheduler=args.scheduler,
    )
    if not args.quiet:
        print(f"report: {path}")
    return 0
