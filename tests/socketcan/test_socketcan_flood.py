"""Lockstep on vcan0 under a 10 k frames/s flood of random extended-ID frames (`cangen -e -g 0.1 ...`).

Every node but the recorder has kernel acceptance filters (python-can `can_filters`), so the flood never
reaches a node's Python code: the bench starts and finishes, its trace equals the unflooded trace byte for
byte (compared with the folder's shared offline run of the same demo, which equals the `--bus virtual`
lockstep trace byte for byte: tests/bench), and the recorder's can.log holds the foreign frames (counted in
nodes.json).
"""

from __future__ import annotations

import shutil
import subprocess

import pytest
from socketcan_bench_support import DEMO_TICKS as TICKS  # the length of the shared offline reference
from socketcan_bench_support import SINGLE_RATE, RunDir, sbw

# the lockstep wait's wall-time failure detector, pinned at 10 s (the default, stated on purpose): under TCG
# with the flood's sender and the recorder busy a node can be descheduled for seconds, and such a timeout
# (an unscheduled absence, a held frame) is the one thing that may change a lockstep trace
OVERRIDES = ["--set", f"duration_s={TICKS / 1000}", "--set", "bench.lockstep_timeout_s=10", *SINGLE_RATE]
FLOOD = ["cangen", "-e", "-g", "0.1", "-I", "r", "-L", "r", "-D", "r", "-i"]
# node start-up under the flood in the TCG VM (imports over 9p, two vCPUs shared with cangen and the
# recorder) took longer than the runner's default 180 s on a loaded host
FLOODED_ENV = {"SBW_HIL_READY_TIMEOUT_S": "900"}


@pytest.fixture(scope="module")
def flooded_and_virtual(vcan_channel, demo_offline, tmp_path_factory):
    if shutil.which("cangen") is None:
        pytest.skip("cangen (can-utils) is not installed")
    out = tmp_path_factory.mktemp("flood")
    flood = subprocess.Popen(
        [*FLOOD[:1], vcan_channel, *FLOOD[1:]], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    try:
        flooded = sbw(
            "run",
            "scenarios/demo.toml",
            "--bus",
            f"socketcan:{vcan_channel}",
            "--out",
            str(out / "flooded"),
            "--no-figures",
            "--quiet",
            *OVERRIDES,
            env=FLOODED_ENV,
        )
    finally:
        flood.terminate()
        flood.wait(10)
    nodes = out / "flooded" / "nodes.json"
    assert flooded.returncode == 0, flooded.stderr + (
        nodes.read_text() if nodes.exists() else "no nodes.json"
    )
    # the unflooded reference: the offline run of the same demo (= the `--bus virtual` lockstep run, byte for
    # byte: tests/bench), shared with the other demo tests of this folder
    return RunDir(out / "flooded"), demo_offline


def test_the_flooded_run_finishes_with_the_unflooded_trace(flooded_and_virtual):
    flooded, virtual = flooded_and_virtual
    nodes = flooded.nodes()
    assert nodes["plant"]["trace_rows"] == TICKS
    assert {n: nodes[n]["late_or_missing"] for n in ("plant", "ecu1", "ecu2", "supervisor")} == dict.fromkeys(
        ("plant", "ecu1", "ecu2", "supervisor"), {}
    )
    assert (flooded.path / "trace.csv").read_bytes() == (virtual.path / "trace.csv").read_bytes()


def test_the_foreign_frames_are_in_can_log_and_never_reached_a_node(flooded_and_virtual):
    flooded, _ = flooded_and_virtual
    nodes = flooded.nodes()
    extended = [line for line in flooded.log_lines() if len(line.split()[2].split("#")[0]) == 8]
    assert len(extended) > 10 * TICKS  # the flood ran while the bench did
    assert nodes["recorder"]["foreign_frames"] >= len(extended)
    for name in ("plant", "ecu1", "ecu2", "supervisor", "injector"):
        # the kernel filters kept them out (what came in before the filter was set is dropped at open)
        assert nodes[name]["unknown_id"] == 0, name
        assert nodes[name]["handler_errors"] == 0, name
