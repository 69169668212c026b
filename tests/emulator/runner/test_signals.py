"""SIGINT and SIGTERM during a run, in every mode: an incomplete run directory, exit 130 / 143, one line on
stderr, every file's last line complete, no process left behind. Signals need a real process: these tests
start `sbw-hil` as a subprocess."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.cli import SINGLE_RATE, netns_available

REPO = Path(__file__).resolve().parents[3]
DEMO = str(REPO / "scenarios/demo.toml")
#: single-rate: the signal path does not depend on the loop rate, and a run slower than 10 s prints progress
LONG = ["--set", "duration_s=60", "--no-figures", *SINGLE_RATE]


def _start(args: list[str], prefix: list[str] | None = None) -> subprocess.Popen:
    cmd = [*(prefix or []), sys.executable, "-m", "emulator", *args]
    return subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_rows(out: Path, proc: subprocess.Popen, timeout_s: float = 240.0) -> None:
    """Until the run is past its start-up: trace.csv is open and frames reach can.log (the trace writer
    keeps its rows in memory until the end, so its size says nothing about the ticks done)."""
    deadline = time.monotonic() + timeout_s
    trace, log = out / "trace.csv", out / "can.log"
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        if trace.exists() and trace.stat().st_size > 0 and log.exists() and log.stat().st_size > 0:
            return
        time.sleep(0.2)
    proc.kill()
    pytest.fail("the run did not start")


def _interrupt_and_check(proc: subprocess.Popen, out: Path, sig: int, status: int, pid: int | None = None):
    os.kill(pid or proc.pid, sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == status, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    name = signal.Signals(sig).name
    assert len(lines) == 1 and f"interrupted by {name} at tick" in lines[0], err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["complete"] is False and metrics["reason"].startswith(f"interrupted by {name} at tick")
    assert (out / "report.md").read_text().startswith(f"INCOMPLETE: interrupted by {name}")
    nodes = json.loads((out / "nodes.json").read_text())
    assert {"plant", "ecu1", "ecu2", "supervisor"} <= {n["name"] for n in nodes}
    for name in ("trace.csv", "can.log", "nodes.json", "metrics.json", "report.md"):
        assert (out / name).read_bytes().endswith(b"\n"), name
    rows = len((out / "trace.csv").read_text().splitlines()) - 1
    assert 0 < rows < 60_000
    return nodes


@pytest.mark.parametrize(("sig", "status"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signal_on_threads(tmp_path, sig, status):
    out = tmp_path / "run"
    proc = _start(["run", DEMO, "--bus", "virtual", "--out", str(out), *LONG])
    _wait_for_rows(out, proc)
    _interrupt_and_check(proc, out, sig, status)


@pytest.mark.parametrize(("sig", "status"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signal_offline(tmp_path, sig, status):
    out = tmp_path / "run"
    proc = _start(["offline", DEMO, "--out", str(out), *LONG])
    _wait_for_rows(out, proc)
    _interrupt_and_check(proc, out, sig, status)


@pytest.mark.slow
@pytest.mark.skipif(not netns_available(), reason="no private network namespace for udp_multicast (root)")
def test_sigterm_on_processes_leaves_no_orphan(tmp_path):
    """Every node its own process (udp_multicast in a private network namespace): the parent forwards the
    stop to each node's process group; each closes its files and writes its counters."""
    out = tmp_path / "run"
    args = ["run", DEMO, "--bus", "udp_multicast:239.74.163.2", "--out", str(out), *LONG]
    proc = _start(args, prefix=[str(REPO / "scripts/netns-run"), "--"])
    _wait_for_rows(out, proc)
    nodes = _interrupt_and_check(proc, out, signal.SIGTERM, 143)
    pids = [n["pid"] for n in nodes]
    assert len(set(pids)) == 6 and proc.pid not in pids
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
