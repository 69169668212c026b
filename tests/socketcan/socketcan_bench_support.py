"""Helpers of the bench tests on a real vcan: run `sbw-hil`, read its run directory.

`sbw` runs the command in this process (tests/cli.py): for `run` this process is the runner and every
node its own OS process, for `offline` the whole run is here. Inside the TCG VM each Python process start
costs tens of seconds of imports over 9p (numpy, cantools, python-can; measured 5-12 s each on a loaded
host), and the runners and offline references of this folder were eleven such processes.

The node processes get SBW_PHYSICS_JIT=0: these tests are about processes and the bus, not the plant's
kernels, and numba's start-up (load LLVM and the cached kernels) costs about 50 s per plant process in
the TCG VM against 1.3 s for the pure-Python kernels (measured; the kernels' equality is tested in
tests/physics, and the VM's inner pytest runs with SBW_PHYSICS_JIT=0 itself).
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
DBC = REPO / "dbc" / "sbw.dbc"
#: what every node process gets on top of this process's environment
CHILD_SETTINGS = {"SBW_PHYSICS_JIT": "0", "PYTHONUNBUFFERED": "1"}
CHILD_ENV = dict(os.environ, **CHILD_SETTINGS)
#: the demo runs of this folder that compare with the shared offline reference (conftest `demo_offline`):
#: 50 ticks past the 0.1 s load step; the late gate fault (0.4 s) is the virtual-bus tests' job. In the TCG
#: VM a lockstep tick costs several process round trips: every tick less is time the group saves
DEMO_TICKS = 150
#: the single-rate bench (current loop at the 1 kHz CAN rate): what these tests check is the SocketCAN
#: transport, and in the TCG VM (pure-Python kernels) the 20 kHz default would cost 10-20x the time;
#: test_socketcan_two_rates.py runs the two-rate bench on vcan0
SINGLE_RATE = ("--set", "ecu.current_loop_hz=1000")
CANFD_FDF = 0x04


def sbw(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """`sbw-hil ARGS` in this process (`emulator.cli.main`), output captured; the node processes of a run
    start with this process's environment plus CHILD_SETTINGS plus `env`."""
    from tests.cli import sbw as sbw_in_process

    with pytest.MonkeyPatch.context() as patch:
        for name, value in {**CHILD_SETTINGS, **(env or {})}.items():
            patch.setenv(name, value)
        return sbw_in_process(*args)


def start_node(name: str, scenario: Path | str, bus: str, out: Path, *extra: str) -> subprocess.Popen:
    """`sbw-hil node NAME ... --announce-ready` as its own process (it prints `ready` once its bus is open)."""
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "emulator",
            "node",
            name,
            "--scenario",
            str(scenario),
            "--bus",
            bus,
            "--out",
            str(out),
            "--stats",
            str(out / "nodes" / f"{name}.json"),
            "--announce-ready",
            *extra,
        ],
        cwd=REPO,
        env=CHILD_ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@dataclass
class RunDir:
    path: Path

    def nodes(self) -> dict[str, dict]:
        return {n["name"]: n for n in json.loads((self.path / "nodes.json").read_text())}

    def trace_rows(self) -> list[dict[str, str]]:
        with open(self.path / "trace.csv", newline="") as fh:
            return list(csv.DictReader(fh))

    def log_lines(self) -> list[str]:
        return [line for line in (self.path / "can.log").read_text().splitlines() if line.strip()]


def frame_of(line: str) -> tuple[int, bytes, bool]:
    """(id, payload, is_fd) of a candump -L line; CAN FD flags are not compared (this kernel adds FDF)."""
    _, _, text = line.split(" ", 2)
    head, _, data = text.partition("#")
    is_fd = data.startswith("#")
    if is_fd:
        data = data[2:]
    return int(head, 16), bytes.fromhex(data), is_fd


def cantools_decode(lines: list[str]) -> list[str]:
    """`cantools decode --single-line dbc/sbw.dbc` of the lines, one output line each: cantools' own
    `decode` subcommand (its argument parser and its decode function), run in this process with the lines
    as its standard input. In this process because a `cantools` process costs about a minute in the TCG
    VM (measured: its `import can` pulls asammdf and pandas, 52 s)."""
    import argparse
    import contextlib
    import io

    from cantools.subparsers import decode

    parser = argparse.ArgumentParser(prog="cantools")
    decode.add_subparser(parser.add_subparsers(dest="subcommand", required=True))
    args = parser.parse_args(["decode", "--single-line", str(DBC)])
    out, stdin = io.StringIO(), sys.stdin
    sys.stdin = io.StringIO("\n".join(lines) + "\n")
    try:
        with contextlib.redirect_stdout(out):
            args.func(args)
    finally:
        sys.stdin = stdin
    return [line for line in out.getvalue().splitlines() if line.strip()]
