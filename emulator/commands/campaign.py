"""`sbw-hil campaign`: a grid of scenario variants x seeds on Dask distributed, resumable, one table."""

from __future__ import annotations

import sys
from pathlib import Path

from emulator.errors import UsageError


def add_arguments(parser) -> None:
    parser.add_argument("campaign", metavar="CAMPAIGN.toml", help="campaign file (base, mode, seeds, [grid])")
    parser.add_argument(
        "--out",
        metavar="DIR",
        help="campaign directory (default runs/campaign-<name>); "
        "an existing one is resumed: only missing or failed runs execute",
    )
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="an existing Dask scheduler (tcp://HOST:PORT) instead of a local cluster",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=2,
        metavar="N",
        help="worker processes of the local cluster (default 2; ignored with --scheduler)",
    )
    parser.add_argument(
        "--connect-timeout",
        type=float,
        default=20.0,
        metavar="S",
        help="how long to wait for the --scheduler to answer (default 20 s)",
    )
    parser.add_argument(
        "--force", action="store_true", help="run every run again (clears DIR's results and runs)"
    )
    parser.add_argument(
        "--keep-on-worker",
        metavar="PATH",
        help="leave each run directory on its worker's machine under PATH/<run_id>/ and "
        "ship back only scenario.toml, metrics.json, nodes.json, report.md",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary line")


def run(args) -> int:
    from emulator.campaign import spec
    from emulator.campaign.driver import run_campaign
    from emulator.runner import busspec
    from emulator.runner.interrupt import SignalStop, catch_signals

    if args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    if args.scheduler is not None and "://" not in args.scheduler:
        raise UsageError(f"--scheduler expects an address like tcp://HOST:PORT, got {args.scheduler!r}")
    campaign = spec.load(args.campaign)
    if campaign.mode == "lockstep":
        busspec.parse(campaign.bus)  # a bad SPEC: one line, exit 2
    out = Path(args.out) if args.out else Path("runs") / f"campaign-{campaign.name}"
    try:
        with catch_signals(raise_stop=True):  # SIGTERM and Ctrl-C end it alike: finished rows stay
            summary = run_campaign(
                campaign,
                out,
                scheduler=args.scheduler,
                workers=args.workers,
                force=args.force,
                progress=not args.quiet and sys.stderr.isatty(),
                keep_on_worker=args.keep_on_worker,
                connect_timeout_s=args.connect_timeout,
            )
    except SignalStop as exc:
        sys.stderr.write(
            f"sbw-hil: campaign stopped by {exc.signal_name}; finished runs are in {out}/results.csv; "
            "the same command resumes it\n"
        )
        return exc.exit_status
    if not args.quiet:
        print(summary.line())
    failed = summary.failed_total
    if failed:
        sys.stderr.write(
            f"sbw-hil: {failed} of {summary.planned} runs failed; their reasons are in {out}/results.csv\n"
        )
    return 1 if failed else 0
