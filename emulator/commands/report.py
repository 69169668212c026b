"""`sbw-hil report DIR`: recompute metrics.json, the figures and report.md of a run directory."""

from __future__ import annotations

from pathlib import Path

from emulator.errors import UsageError


def add_arguments(parser) -> None:
    parser.add_argument("run_dir", metavar="DIR", help="a run directory (with scenario.toml and trace.csv)")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")


def run(args) -> int:
    from emulator.report import write_report

    run_dir = Path(args.run_dir)
    for name in ("scenario.toml", "trace.csv"):
        if not (run_dir / name).is_file():
            raise UsageError(f"{run_dir} is not a run directory (no {name})")
    write_report(run_dir, figures=not args.no_figures)
    print(f"report: {run_dir / 'report.md'}")
    return 0
