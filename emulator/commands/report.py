"""`sbw-hil report DIR`: recompute metrics.json, the figures and report.md of a run directory.

A directory left by a run that did not complete (a signal, a killed process, a cut file) is reported as
incomplete: report.md's first line says INCOMPLETE and what is missing, stderr says it in one line and the
exit status is 1.
"""

from __future__ import annotations

from pathlib import Path

from emulator.errors import UsageError
from emulator.outcome import EXIT_INCOMPLETE


def add_arguments(parser) -> None:
    parser.add_argument("run_dir", metavar="DIR", help="a run directory (with scenario.toml and trace.csv)")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")


def run(args) -> int:
    import sys

    from emulator import figure_process
    from emulator.report import write_report

    run_dir = Path(args.run_dir)
    if not run_dir.is_dir():
        raise UsageError(f"{run_dir} is not a run directory (no such directory)")
    # its matplotlib import overlaps reading the trace and the metrics; it draws over two processes
    with figure_process.started(not args.no_figures) as figures:
        result = write_report(run_dir, figures=figures or not args.no_figures)
    print(f"report: {run_dir / 'report.md'}")
    if not result.get("complete"):
        sys.stderr.write(f"sbw-hil: incomplete run: {result.get('reason')}\n")
        return EXIT_INCOMPLETE
    return 0
