"""Arguments and steps shared by the commands that run a scenario (run, node, offline)."""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from emulator.errors import UsageError, one_line
from emulator.outcome import EXIT_INCOMPLETE, RunOutcome, from_nodes, interrupted
from emulator.runner.interrupt import Interrupt

if TYPE_CHECKING:  # emulator.scenario (numpy, the physics' parameters) is imported when a command loads
    # one: `build_parser` imports every command module, and `offline` starts its figure process first
    from emulator.figure_process import FigureProcess
    from emulator.scenario import Scenario


def add_scenario_arguments(parser: argparse.ArgumentParser, positional: bool = True) -> None:
    if positional:
        parser.add_argument("scenario", metavar="SCENARIO.toml", help="scenario file")
    add_overrides_argument(parser)
    parser.add_argument(
        "--out",
        metavar="DIR",
        help="run directory (default runs/<name>-<time>); an existing non-empty one is refused unless --force",
    )
    parser.add_argument(
        "--force", action="store_true", help="with --out: replace the run files of an existing run directory"
    )


def add_overrides_argument(
    parser: argparse.ArgumentParser,
    help_text: str = "override a scenario key, dotted for tables (--set motor1.R=0.7185, --set faults.0.t=0.2)",
) -> None:
    """`--set KEY=VALUE` (repeatable) into `args.overrides`."""
    parser.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help=help_text
    )


def add_bus_arguments(parser: argparse.ArgumentParser) -> None:
    """`--bus`, `--io-bus` and `--log`, the same on `run` and `node`."""
    parser.add_argument(
        "--bus",
        metavar="SPEC",
        help="virtual[:CHANNEL], local[:CHANNEL], socketcan:IFACE, udp_multicast:GROUP or "
        "interface:channel, optionally ,bitrate=B,data_bitrate=B or ,profile=fd-1m-5m",
    )
    parser.add_argument(
        "--io-bus",
        metavar="SPEC",
        help="a bus of its own for the io segment (DBC SbwSegment io: plant I/O); "
        "default: both segments on --bus",
    )
    parser.add_argument(
        "--log",
        dest="logs",
        action="append",
        default=[],
        metavar="FILE",
        help="an extra log of every frame (repeatable): .asc, .blf, .mf4 or .log, written by "
        "python-can's can.Logger; a relative FILE goes into the run directory",
    )


def bus_layout(args):
    """(--bus, --io-bus) as BusSpecs; one line and exit 2 if they name the same bus."""
    from emulator.runner import busspec

    control = busspec.parse(args.bus)
    io = None
    if getattr(args, "io_bus", None):
        try:
            io = busspec.parse(args.io_bus)
        except UsageError as exc:  # busspec speaks of --bus
            raise UsageError(str(exc).replace("--bus", "--io-bus", 1)) from None
    if io is not None and (io.interface, io.channel) == (control.interface, control.channel):
        raise UsageError(f"--io-bus {args.io_bus} is the same bus as --bus; leave --io-bus out for one bus")
    if io is not None and io.multiprocess != control.multiprocess:
        raise UsageError(
            f"--io-bus {args.io_bus} and --bus {control} must both be process buses "
            "(socketcan, udp_multicast) or both in-process"
        )
    return control, io


def log_paths(args, out: Path) -> list[Path]:
    """The `--log` files (relative ones inside `out`), each checked for a format that holds CAN FD."""
    from emulator.nodes.canlog import check_log_path

    paths = []
    for item in getattr(args, "logs", []) or []:
        path = check_log_path(item)
        paths.append(path if path.is_absolute() else out / path)
    return paths


def warn_events_after_end(scen: Scenario) -> None:
    """One warning line when load steps or faults lie at or after the run's end (never given metrics)."""
    from emulator.scenario import events_after_end

    late = events_after_end(scen)
    if late:
        sys.stderr.write(
            f"sbw-hil: warning: {', '.join(late)}: at or after the run's end (duration_s = "
            f"{scen.duration_s:g} s): they never happen and get no metrics\n"
        )


def load_scenario(path: str, overrides: list[str], clock: str | None = None) -> Scenario:
    from emulator import scenario

    overrides = list(overrides)
    if clock is not None:
        overrides.append(f"clock={clock}")
    return scenario.load(path, overrides)


#: what a run writes into its directory; --force removes these (and nothing else) before a new run
RUN_FILES = (
    "scenario.toml",
    "trace.csv",
    "can.log",
    "metrics.json",
    "nodes.json",
    "report.md",
    "tick_lateness_us.csv",
)
RUN_PATTERNS = ("*.png", "nodes/*.json", "*.blf", "*.asc", "*.mf4", "*.trc", "*.csv.gz")


def safe_name(name: str) -> str:
    """A scenario name as one path component: letters, digits, '.', '_' and '-' only, never '..'."""
    cleaned = re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._-")
    return cleaned[:80] or "run"


def run_dir_for(args, scen: Scenario) -> Path:
    """The run directory: --out (refused when it holds files, unless --force), or a new one under runs/."""
    if args.out:
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise UsageError(f"--out {out}: exists and is not a directory")
        if out.is_dir() and any(out.iterdir()):
            if not getattr(args, "force", False):
                raise UsageError(
                    f"--out {out}: directory is not empty (a run is there?); "
                    "give --force to replace its run files"
                )
            _remove_run_files(out)
    else:
        stem = Path("runs") / f"{safe_name(scen.name)}-{time.strftime('%Y%m%d-%H%M%S')}"
        out, n = stem, 1
        while out.exists():
            n += 1
            out = stem.with_name(f"{stem.name}-{n}")
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / "scenario.toml").write_text(scen.to_toml(), encoding="utf-8")
    except OSError as exc:
        raise UsageError(f"cannot write the run directory {out}: {exc.strerror or exc}") from None
    return out


def _remove_run_files(out: Path) -> None:
    try:
        for name in RUN_FILES:
            (out / name).unlink(missing_ok=True)
        for pattern in RUN_PATTERNS:
            for path in out.glob(pattern):
                if path.is_file():
                    path.unlink()
    except OSError as exc:
        raise UsageError(
            f"--force: cannot remove the old run files in {out}: {exc.strerror or exc}"
        ) from None


def write_nodes(out: Path, records: list[dict]) -> None:
    (out / "nodes.json").write_text(json.dumps(records, indent=2) + "\n", encoding="utf-8")


def finish_run(
    out: Path,
    records: list[dict],
    outcome: RunOutcome,
    *,
    figures: bool | FigureProcess,
    quiet: bool,
    announce: bool = True,
    proto=None,
) -> int:
    """nodes.json, metrics.json and the report of a run that ended (completely or not); the exit status.

    An incomplete run says so in one line on stderr (unless `announce` is False: the caller says it).
    `proto`: the run's loaded Protocol, if the caller has one (the report needs the DBC's names)."""
    from emulator.report import write_report

    write_nodes(out, records)
    result = write_report(out, figures=figures, outcome=outcome, proto=proto)
    if not quiet:
        print(f"run directory: {out}")
    if not result.get("complete", False) and announce:
        reason = result.get("reason") or outcome.reason
        sys.stderr.write(f"sbw-hil: run incomplete: {one_line(str(reason))} (run directory: {out})\n")
    if not result.get("complete", False):
        return outcome.exit_status if not outcome.complete else EXIT_INCOMPLETE
    return 0


def finish_bench_run(
    args: argparse.Namespace,
    out: Path,
    records: list[dict],
    scen: Scenario,
    interrupt: Interrupt,
    figures: FigureProcess | None,
    proto=None,
) -> int:
    """`finish_run` of a bench run (offline or on a bus) that ended: its outcome from the records and the
    signal; the figures in the run's started figure process, else drawn here unless --no-figures."""
    return finish_run(
        out,
        records,
        outcome_of(records, scen, interrupt),
        figures=figures or not args.no_figures,
        quiet=args.quiet,
        proto=proto,
    )


def outcome_of(records: list[dict], scen: Scenario, interrupt: Interrupt) -> RunOutcome:
    """A signal first (130/143), else what the nodes tell (divergence, a node that died, a short run)."""
    if interrupt.signum is not None:
        plant = next((r for r in records if r.get("name") == "plant"), {})
        return interrupted(interrupt.signum, plant.get("trace_rows"))
    return from_nodes(records, scen.n_ticks)
