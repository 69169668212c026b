"""Run `sbw-hil` in this process (`emulator.cli.main` with stdout and stderr captured), as a test
would a subprocess: returncode, stdout, stderr. Where the point is a separate process (the console
script itself, node processes, signals), tests spawn one instead."""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
#: `--set` of the single-rate bench (current loop at the 1 kHz CAN rate of every scenario here) for tests
#: that are not about the current-loop rate: the default, the 20 kHz PWM rate, runs about 10x slower, and
#: tests/bench (demo, two rates, lockstep faults) and the SocketCAN two-rate test cover it
SINGLE_RATE_SETTING = "ecu.current_loop_hz=1000"
SINGLE_RATE = ("--set", SINGLE_RATE_SETTING)


def sbw(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    from emulator.cli import main

    out, err = io.StringIO(), io.StringIO()
    previous = os.getcwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                returncode = main(list(args))
            except SystemExit as exc:  # argparse: --help, usage errors
                returncode = exc.code if isinstance(exc.code, int) else int(exc.code is not None)
    finally:
        os.chdir(previous)
    return subprocess.CompletedProcess(list(args), returncode, out.getvalue(), err.getvalue())


def netns_available() -> bool:
    """Whether `scripts/netns-run` can make a private network namespace here (root, unshare): where
    udp_multicast may run (every node its own process) without traffic leaving the machine."""
    import shutil

    if shutil.which("unshare") is None:
        return False
    probe = subprocess.run([str(REPO / "scripts/netns-run"), "--", "true"], capture_output=True)
    return probe.returncode == 0
