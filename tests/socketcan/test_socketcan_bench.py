"""The bench on a real vcan0: every node its own OS process, candump started by the test sees it all.

One lockstep demo run (shortened: the TCG VM makes a lockstep tick cost a few ms of round trips), with
`candump -L vcan0` started here before the run; then:
- nodes.json has six distinct pids, none of them this test's;
- the capture decodes with `cantools decode dbc/sbw.dbc` with no unknown frame;
- capture and the recorder's can.log hold the same frames (id, payload), each ID's in the same order;
- the trace equals `sbw-hil offline`'s of the same scenario exactly (lockstep is bit-for-bit).
"""

from __future__ import annotations

import os

import pytest
from socketcan_bench_support import DEMO_TICKS, SINGLE_RATE, RunDir, cantools_decode, frame_of, sbw

OVERRIDES = ["--set", f"duration_s={DEMO_TICKS / 1000}", *SINGLE_RATE]


@pytest.fixture(scope="module")
def demo_on_vcan(vcan_channel, demo_offline, tmp_path_factory):
    from socketcan_support import CandumpCapture

    out = tmp_path_factory.mktemp("demo-vcan")
    with CandumpCapture(vcan_channel) as capture:
        done = sbw(
            "run",
            "scenarios/demo.toml",
            "--bus",
            f"socketcan:{vcan_channel}",
            "--out",
            str(out / "run"),
            "--no-figures",
            "--quiet",
            *OVERRIDES,
        )
        run = RunDir(out / "run")
        expected = len(run.log_lines()) if (out / "run" / "can.log").exists() else 0
        lines = capture.stop(expect=expected)
    assert done.returncode == 0, done.stderr
    return run, lines, demo_offline


def test_every_node_is_its_own_process(demo_on_vcan):
    run, _, _ = demo_on_vcan
    nodes = run.nodes()
    assert sorted(nodes) == sorted(["recorder", "ecu1", "ecu2", "supervisor", "injector", "plant"])
    pids = [n["pid"] for n in nodes.values()]
    assert len(set(pids)) == 6 and os.getpid() not in pids
    assert all(n["exit_status"] == 0 for n in nodes.values()), {k: n["exit_status"] for k, n in nodes.items()}
    assert all(n["bus"] == "socketcan:vcan0" for n in nodes.values())
    assert nodes["plant"]["trace_rows"] == DEMO_TICKS
    for name in ("ecu1", "ecu2", "supervisor", "plant"):
        assert nodes[name]["handler_errors"] == 0
        assert nodes[name]["late_or_missing"] == {}, name  # lockstep never timed out on a frame


def test_candump_capture_decodes_with_cantools_without_unknown_frames(demo_on_vcan):
    _, lines, _ = demo_on_vcan
    assert len(lines) > 10 * DEMO_TICKS  # 10 frames per tick, plus the handshake
    decoded = cantools_decode(lines)
    assert len(decoded) == len(lines)
    unknown = [line for line in decoded if "Unknown frame id" in line]
    assert unknown == []
    assert sum(" :: PLANT_Tick(" in line for line in decoded) >= DEMO_TICKS
    assert sum(" :: ECU1_Duty(" in line for line in decoded) == DEMO_TICKS


def test_capture_and_can_log_hold_the_same_frames(demo_on_vcan):
    run, lines, _ = demo_on_vcan
    logged = run.log_lines()
    assert len(lines) == len(logged) == run.nodes()["recorder"]["frames_received"]
    # the same frames; each message's frames in the same order (two vCPUs may deliver two senders' frames
    # to two sockets in different interleavings, so the global order is not compared)
    assert sorted(map(frame_of, lines)) == sorted(map(frame_of, logged))
    assert _per_id(lines) == _per_id(logged)
    sent = sum(n.get("frames_sent", 0) for n in run.nodes().values())
    assert len(logged) == sent  # every frame any node sent is on the bus and in the log


def _per_id(lines: list[str]) -> dict[int, list[bytes]]:
    out: dict[int, list[bytes]] = {}
    for frame_id, data, _ in map(frame_of, lines):
        out.setdefault(frame_id, []).append(data)
    return out


def test_trace_equals_the_offline_trace_exactly(demo_on_vcan):
    run, _, offline = demo_on_vcan
    assert (run.path / "trace.csv").read_bytes() == (offline.path / "trace.csv").read_bytes()
