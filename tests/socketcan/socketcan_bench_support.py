"""Helpers of the bench tests on a real vcan: run `sbw-hil` as a child process, read its run directory.

The children get SBW_PHYSICS_JIT=0: these tests are about processes and the bus, not the plant's
kernels, and numba's start-up (load LLVM and the cached kernels) costs about 50 s per plant process in
the TCG VM against 1.3 s for the pure-Python kernels (measured; the kernels' equality is tested in
tests/physics).
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
DBC = REPO / "dbc" / "sbw.dbc"
CHILD_ENV = dict(os.environ, SBW_PHYSICS_JIT="0", PYTHONUNBUFFERED="1")
RUN_TIMEOUT_S = 600.0
#: the demo runs of this folder that compare with the shared offline reference (conftest `demo_offline`):
#: past the 0.1 s load step; the late gate fault (0.4 s) is the virtual-bus tests' job
DEMO_TICKS = 250
#: the single-rate bench (current loop at the 1 kHz CAN rate): what these tests check is the SocketCAN
#: transport, and in the TCG VM (pure-Python kernels) the 20 kHz default would cost 10-20x the time;
#: test_socketcan_two_rates.py runs the two-rate bench on vcan0
SINGLE_RATE = ("--set", "ecu.current_loop_hz=1000")
CANFD_FDF = 0x04


def sbw(*args: str, timeout_s: float = RUN_TIMEOUT_S, env: dict | None = None) -> subprocess.CompletedProcess:
    """`sbw-hil ARGS` as a child process (environment `env`, default CHILD_ENV), output captured."""
    return subprocess.run(
        [sys.executable, "-m", "emulator", *args],
        cwd=REPO,
        env=CHILD_ENV if env is None else env,
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )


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
