"""Two buses on real vcan devices: `--bus socketcan:vcan0 --io-bus socketcan:vcan1`.

The messages whose DBC attribute SbwSegment is `io` (plant I/O) travel on vcan1 only, the others (the
steer-by-wire network) on vcan0 only: candump on each device, started here, shows it. The run is the
one-bus run: its trace equals `sbw-hil offline`'s byte for byte, as the one-bus run's does
(test_socketcan_bench.py). Frame faults coexist with the two buses: the victim's own segment is the next
free vcan device (vcan2, created here), the injector's gateway forwards it to vcan0, io stays on vcan1.
"""

from __future__ import annotations

import pytest
from socketcan_bench_support import DEMO_TICKS as TICKS  # the length of the shared offline reference
from socketcan_bench_support import SINGLE_RATE, RunDir, frame_of, sbw

# the TCG VM on a loaded host can stall a process for seconds; a lockstep wait that ran into its wall-clock
# timeout (an unscheduled absence) would make the trace depart from offline's: this test is about the
# buses, so the timeout is pinned at 10 s (the default, stated here on purpose)
SLOW_VM = ["--set", "bench.lockstep_timeout_s=10", *SINGLE_RATE]
OVERRIDES = ["--set", f"duration_s={TICKS / 1000}", *SLOW_VM]
FAULTS = "faults=[{t=0.05,kind='frame_drop',message='SUP_MotorCmd',duration_s=0.004}]"


def _segment_ids() -> dict[str, set[int]]:
    from emulator.protocol import Protocol

    proto = Protocol.load()
    out: dict[str, set[int]] = {"control": set(), "io": set()}
    for spec in proto.specs():
        out[spec.segment].add(spec.frame_id)
    return out


@pytest.fixture(scope="module")
def two_bus_demo(vcan_channel, vcan_second_channel, demo_offline, tmp_path_factory):
    from socketcan_support import CandumpCapture

    out = tmp_path_factory.mktemp("two-buses")
    with CandumpCapture(vcan_channel) as control_capture, CandumpCapture(vcan_second_channel) as io_capture:
        done = sbw(
            "run",
            "scenarios/demo.toml",
            "--bus",
            f"socketcan:{vcan_channel}",
            "--io-bus",
            f"socketcan:{vcan_second_channel}",
            "--out",
            str(out / "run"),
            "--no-figures",
            "--quiet",
            *OVERRIDES,
        )
        run = RunDir(out / "run")
        control_lines = control_capture.stop()
        io_lines = io_capture.stop()
    assert done.returncode == 0, done.stderr
    return run, demo_offline, control_lines, io_lines


def test_vcan0_carries_only_control_ids_and_vcan1_only_io_ids(two_bus_demo):
    run, _, control_lines, io_lines = two_bus_demo
    ids = _segment_ids()
    on_control = {frame_of(line)[0] for line in control_lines}
    on_io = {frame_of(line)[0] for line in io_lines}
    assert on_control <= ids["control"] and on_io <= ids["io"]
    sent_io = {i for i in ids["io"] if i != 0x100}  # FI_GateFault: the demo's fault is armed once, on io
    assert sent_io <= on_io and len(on_control) >= 10, (on_control, on_io)
    assert sum(frame_of(line)[0] == 0x58 for line in io_lines) == TICKS  # ECU1_Duty, once per tick


def test_the_recorder_logs_both_buses_each_frame_with_its_channel(
    two_bus_demo, vcan_channel, vcan_second_channel
):
    run, _, control_lines, io_lines = two_bus_demo
    ids = _segment_ids()
    logged = run.log_lines()
    assert len(logged) == len(control_lines) + len(io_lines)
    for line in logged:
        channel = line.split()[1]
        expected = vcan_second_channel if frame_of(line)[0] in ids["io"] else vcan_channel
        assert channel == expected, line
    nodes = run.nodes()
    assert all(
        n["bus"] == f"socketcan:{vcan_channel} + io socketcan:{vcan_second_channel}" for n in nodes.values()
    )
    assert all(n["exit_status"] == 0 for n in nodes.values())


def test_the_two_bus_run_equals_the_one_bus_run(two_bus_demo):
    run, offline, _, _ = two_bus_demo
    for name, node in run.nodes().items():
        assert not node.get("late_or_missing"), (
            name,
            node.get("late_or_missing"),
        )  # no lockstep wait timed out
    assert (run.path / "trace.csv").read_bytes() == (offline.path / "trace.csv").read_bytes()


@pytest.fixture(scope="module")
def third_vcan(vcan_channel):
    from socketcan_support import create_vcan, delete_vcan, usable_vcan

    name = "vcan2"
    existed = usable_vcan(name)[0]
    if not existed:
        ok, why = create_vcan(name)
        if not ok:
            pytest.skip(f"cannot create {name}: {why}")
    yield name
    if not existed:
        delete_vcan(name)


def test_frame_faults_put_the_victim_on_the_next_free_vcan(
    vcan_channel, vcan_second_channel, third_vcan, tmp_path
):
    overrides = ["--set", "duration_s=0.1", "--set", FAULTS, *SLOW_VM]
    done = sbw(
        "run",
        "scenarios/faults/frame_loss.toml",
        "--bus",
        f"socketcan:{vcan_channel}",
        "--io-bus",
        f"socketcan:{vcan_second_channel}",
        "--out",
        str(tmp_path / "run"),
        "--no-figures",
        "--quiet",
        *overrides,
    )
    assert done.returncode == 0, done.stderr
    nodes = RunDir(tmp_path / "run").nodes()
    assert nodes["supervisor"]["bus"] == f"socketcan:{third_vcan} + io socketcan:{vcan_second_channel}"
    assert nodes["injector"]["gateway"]["dropped"] == 5
    offline = sbw(
        "offline",
        "scenarios/faults/frame_loss.toml",
        "--out",
        str(tmp_path / "offline"),
        "--no-figures",
        "--quiet",
        *overrides,
    )
    assert offline.returncode == 0, offline.stderr
    assert (tmp_path / "run" / "trace.csv").read_bytes() == (tmp_path / "offline" / "trace.csv").read_bytes()
