"""The `sbw-hil` command line: one subcommand per module of `emulator.commands`."""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from emulator import __version__
from emulator.commands import COMMANDS
from emulator.errors import UsageError, one_line


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line on stderr and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {one_line(message)}\n")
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


#: exit status of a command that failed on a bug of ours (not the user's input): one line, no traceback
EXIT_INTERNAL_ERROR = 70  # EX_SOFTWARE of sysexits.h
DEBUG_ENV = "SBW_HIL_DEBUG"


def main(argv: list[str] | None = None) -> int:
    """The command of `argv`, its exit status. Without `argv` (the console script, `python -m emulator`)
    the command has this process to itself (`args.own_process`) and may make process-wide choices, such as
    the kernels of `emulator.kernel_choice`; with it (a caller's process, e.g. a test's) it makes none."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # a usage error (2), or --help / --version (0): a status, not an exit
        return exc.code if isinstance(exc.code, int) else 2
    if args.command is None:
        sys.stderr.write(
            f"sbw-hil: error: a command is required: {', '.join(COMMANDS)} (sbw-hil -h for help)\n"
        )
        return 2
    args.own_process = argv is None
    try:
        return int(args._module.run(args) or 0)
    except UsageError as exc:
        sys.stderr.write(f"sbw-hil: error: {one_line(str(exc))}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("sbw-hil: interrupted\n")
        return 130
    except BrokenPipeError:  # the reader of our stdout went away (| head): nothing left to say
        _silence_stdout()
        return 0
    except RecursionError:
        sys.stderr.write("sbw-hil: error: input nested too deeply to process\n")
        return 2
    except Exception as exc:  # noqa: BLE001 - the last resort: one line, never a traceback
        if os.environ.get(DEBUG_ENV):
            raise
        text = one_line(str(exc)) or "no message"
        sys.stderr.write(
            f"sbw-hil: internal error in '{args._name}': {type(exc).__name__}: {text} "
            f"(a bug: please report it; {DEBUG_ENV}=1 shows the traceback)\n"
        )
        return EXIT_INTERNAL_ERROR


def _silence_stdout() -> None:
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
