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
