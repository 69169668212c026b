"""Arguments and steps shared by the commands that run a scenario (run, node, offline)."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from emulator import scenario as scenario_mod
from emulator.errors import UsageError


def add_scenario_arguments(parser: argparse.ArgumentParser, positional: bool = True) -> None:
    if positional:
        parser.add_argument("scenario", metavar="SCENARIO.toml", help="scenario file")
    add_overrides_argument(parser)
    parser.add_argument("--out", metavar="DIR", help="run directory (default runs/<name>-<time>)")


def add_overrides_argument(parser: argparse.ArgumentParser) -> None:
    """`--set KEY=VALUE` (repeatable) into `args.overrides`."""
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario key, dotted for tables (--set motor1.R=0.7185)",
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


def load_scenario(path: str, overrides: list[str], clock: str | None = None) -> scenario_mod.Scenario:
    overrides = list(overrides)
    if clock is not None:
        overrides.append(f"clock={clock}")
    return scenario_mod.load(path, overrides)


def run_dir_for(args, scen: scenario_mod.Scenario) -> Path:
    out = Path(args.out) if args.out else Path("runs") / f"{scen.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot create run directory {out}: {exc.strerror}") from None
    (out / "scenario.toml").write_text(scen.to_toml(), encoding="utf-8")
    return out


def write_nodes(out: Path, records: list[dict]) -> None:
    (out / "nodes.json").write_text(json.dumps(records, indent=2) + "\n", encoding="utf-8")
