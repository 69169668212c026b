"""A realtime run with every node its own OS process (udp_multicast inside a private network namespace):
the computing nodes warm up before the handshake, and the plant's trace, longer than one writer block,
comes whole out of the trace writer process. No timing is asserted here: the lateness and CPU figures are
scripts/bench_realtime.py's, measured on a quiet machine."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.cli import REPO, netns_available

TICKS = 2200  # more than two of the trace writer's 1024-row blocks


@pytest.mark.slow
@pytest.mark.skipif(not netns_available(), reason="no private network namespace for udp_multicast (root)")
def test_a_realtime_run_on_processes_warms_up_and_writes_its_whole_trace(tmp_path):
    out = tmp_path / "rt"
    proc = subprocess.run(
        [str(REPO / "scripts/netns-run"), "--", sys.executable, "-m", "emulator", "run"]
        + ["scenarios/realtime_60s.toml", "--bus", "udp_multicast:239.74.163.4", "--clock", "realtime"]
        + ["--out", str(out), "--no-figures", "--quiet", "--set", f"duration_s={TICKS / 1000}"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=600,
    )
    nodes = {n["name"]: n for n in json.loads((out / "nodes.json").read_text())}
    plant = nodes["plant"]
    # a divergence (the run's own outcome) is the bench's honest answer to a starved machine; the trace
    # must be whole either way: its header and one row per tick the plant ran
    assert proc.returncode == 0 or "diverged" in (plant.get("end_reason") or ""), proc.stderr
    rows = (out / "trace.csv").read_text().splitlines()
    assert len(rows) == 1 + plant["trace_rows"] and plant["trace_rows"] == plant["ticks"]
    assert plant["children_cpu_s"] > 0  # the writer process formatted the blocks, and its CPU is counted
    for name in ("plant", "ecu1", "ecu2", "supervisor"):
        assert nodes[name]["realtime"]["warm_up_s"] > 0, name
    assert nodes["injector"]["realtime"]["warm_up_s"] is None
