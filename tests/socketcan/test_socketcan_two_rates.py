"""The two-rate bench (CAN at 1 kHz, the current loop at 20 kHz on the io segment) on a real vcan0: every
node its own OS process, lockstep waiting per io period; the trace and every message's frames equal
`sbw-hil offline`'s of the same scenario exactly. Short (0.02 s = 400 io periods): under TCG every io
period is a round trip of a few ms between the plant and ECU processes."""

from __future__ import annotations

import subprocess

import pytest
from socketcan_bench_support import RunDir, frame_of, sbw

SCENARIO = "scenarios/paper/e3_fault_early.toml"
DURATION_S = 0.02
CURRENT_LOOP_HZ = 20000
OVERRIDES = [
    "--set",
    "controller=pi",
    "--set",
    f"duration_s={DURATION_S}",
    "--set",
    f"ecu.current_loop_hz={CURRENT_LOOP_HZ}",
]
#: the messages of the start-up handshake (the clock's waiting ticks, the hellos with their own E2E counters,
#: the injector's arming frames FI_GateFault / FI_FaultNotice, sent again on every waiting tick): a bus has as
#: many as start-up timing makes, offline has none of the waiting ones, so they are not compared
HANDSHAKE_IDS = {0x0A0, 0x100, 0x110, 0x701, 0x702, 0x703, 0x705}


@pytest.fixture(scope="module")
def two_rates_on_vcan(vcan_channel, tmp_path_factory):
    out = tmp_path_factory.mktemp("two-rates-vcan")
    common = ["--out", str(out / "run"), "--no-figures", "--quiet", *OVERRIDES]
    done = sbw("run", SCENARIO, "--bus", f"socketcan:{vcan_channel}", *common)
    assert done.returncode == 0, done.stderr
    offline = sbw("offline", SCENARIO, "--out", str(out / "offline"), "--no-figures", "--quiet", *OVERRIDES)
    assert offline.returncode == 0, offline.stderr
    return RunDir(out / "run"), RunDir(out / "offline")


def _per_id(run: RunDir) -> dict[int, list[bytes]]:
    out: dict[int, list[bytes]] = {}
    for frame_id, data, _ in map(frame_of, run.log_lines()):
        if frame_id not in HANDSHAKE_IDS:
            out.setdefault(frame_id, []).append(data)
    return out


def test_two_rate_lockstep_on_vcan_equals_offline(two_rates_on_vcan):
    run, offline = two_rates_on_vcan
    assert (run.path / "trace.csv").read_bytes() == (offline.path / "trace.csv").read_bytes()
    on_bus, off = _per_id(run), _per_id(offline)
    assert on_bus == off
    nodes = run.nodes()
    assert len({n["pid"] for n in nodes.values()}) == 6
    n_io = round(DURATION_S * CURRENT_LOOP_HZ)
    assert nodes["plant"]["io_link"]["io_periods"] == n_io
    assert nodes["plant"]["io_link"]["current_loop_hz_run"] == pytest.approx(CURRENT_LOOP_HZ)
    for name in ("ecu1", "ecu2", "supervisor", "plant"):
        assert nodes[name]["late_or_missing"] == {}, name  # lockstep never timed out on a frame


@pytest.mark.vm_host
def test_two_rate_lockstep_on_udp_multicast_processes_equals_offline(tmp_path):
    """The same run with every node its own process on udp_multicast, inside scripts/netns-run (on the host,
    as root: multicast never leaves the private namespace)."""
    import os
    import sys

    from socketcan_bench_support import CHILD_ENV, REPO

    if os.geteuid() != 0:
        pytest.skip("netns-run needs root (unshare --net)")
    common = ["--no-figures", "--quiet", *OVERRIDES]
    bus_run = subprocess.run(
        [str(REPO / "scripts" / "netns-run"), "--", sys.executable, "-m", "emulator", "run", SCENARIO,
         "--bus", "udp_multicast:239.74.170.1", "--out", str(tmp_path / "run"), *common],
        cwd=REPO, env=CHILD_ENV, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert bus_run.returncode == 0, bus_run.stderr
    offline = sbw("offline", SCENARIO, "--out", str(tmp_path / "offline"), *common)
    assert offline.returncode == 0, offline.stderr
    run, off = RunDir(tmp_path / "run"), RunDir(tmp_path / "offline")
    assert (run.path / "trace.csv").read_bytes() == (off.path / "trace.csv").read_bytes()
    assert _per_id(run) == _per_id(off)
    assert len({n["pid"] for n in run.nodes().values()}) == 6
