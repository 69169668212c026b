"""The `sbw-hil` command line: one subcommand per module of `emulator.commands`."""

from __future__ import annotations

import argparse
import importlib
import sys

from emulator import __version__
from emulator.commands import COMMANDS
from emulator.errors import UsageError


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line on stderr and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="sbw-hil", description=__doc__)
    parser.add_argument("--version", action="version", version=f"sbw-hil {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, (module_name, help_text) in COMMANDS.items():
        module = importlib.import_module(f"emulator.commands.{module_name}")
        command_parser = sub.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(command_parser)
        command_parser.set_defaults(_module=module, _name=name)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return int(args._module.run(args) or 0)
    except UsageError as exc:
        sys.stderr.write(f"sbw-hil: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("sbw-hil: interrupted\n")
        return 130
