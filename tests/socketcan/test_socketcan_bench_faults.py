"""Frame faults on vcan: the victim (the supervisor, sender of SUP_MotorCmd) runs on its own vcan1 and the
injector process gateways vcan1 <-> vcan0 through the scenario's frame-fault rules.

Why the injector's gateway and not kernel cangw rules: the rules are time windows in bench ticks, and a
cangw rule is static; adding/removing it when the injector sees PLANT_Tick(k) races with the very frame
it must hit (the supervisor sends SUP_MotorCmd(k) in parallel), so the counts would not be exact. The
gateway decides by the tick each frame carries, with the same WireFaults object the offline runner uses.
The ECUs' E2E counters must show exactly the injected faults and equal the offline run's, and the whole
run must equal offline's byte for byte: lockstep knows from the scenario which frames the gateway drops
or delays and never waits for them (emulator.runner.fault_schedule).
"""

from __future__ import annotations

import pytest
from socketcan_bench_support import SINGLE_RATE, RunDir, cantools_decode, frame_of, sbw

FAULTS = (
    "faults=[{t=0.05,kind='frame_drop',message='SUP_MotorCmd',duration_s=0.004},"
    "{t=0.08,kind='frame_delay',message='SUP_MotorCmd',duration_s=0.002,delay_ticks=2},"
    "{t=0.11,kind='frame_corrupt',message='SUP_MotorCmd',duration_s=0.004}]"
)
OVERRIDES = ["--set", "duration_s=0.12", "--set", FAULTS, *SINGLE_RATE]  # to 5 ticks past the last fault
DROPPED, DELAYED, CORRUPTED = 5, 3, 5  # ticks 50-54, 80-82, 110-114 (windows include both ends)


@pytest.fixture(scope="module")
def faults_on_vcan(vcan_channel, vcan_second_channel, tmp_path_factory):
    from socketcan_support import CandumpCapture

    out = tmp_path_factory.mktemp("faults-vcan")
    with CandumpCapture(vcan_channel) as main_capture, CandumpCapture(vcan_second_channel) as segment_capture:
        done = sbw(
            "run",
            "scenarios/faults/frame_loss.toml",
            "--bus",
            f"socketcan:{vcan_channel}",
            "--out",
            str(out / "run"),
            "--no-figures",
            "--quiet",
            *OVERRIDES,
        )
        run = RunDir(out / "run")
        main_lines = main_capture.stop(expect=len(run.log_lines()) if done.returncode == 0 else None)
        segment_lines = segment_capture.stop()
    assert done.returncode == 0, done.stderr
    offline = sbw(
        "offline",
        "scenarios/faults/frame_loss.toml",
        "--out",
        str(out / "offline"),
        "--no-figures",
        "--quiet",
        *OVERRIDES,
    )
    assert offline.returncode == 0, offline.stderr
    return run, RunDir(out / "offline"), main_lines, segment_lines


def test_victim_runs_on_its_own_vcan_and_the_gateway_counts_each_fault(faults_on_vcan, vcan_second_channel):
    run, _, _, _ = faults_on_vcan
    nodes = run.nodes()
    assert nodes["supervisor"]["bus"] == f"socketcan:{vcan_second_channel}"
    assert all(n["exit_status"] == 0 for n in nodes.values())
    gateway = nodes["injector"]["gateway"]
    assert (gateway["dropped"], gateway["delayed"], gateway["corrupted"]) == (DROPPED, DELAYED, CORRUPTED)
    assert gateway["forward_errors"] == 0


def test_ecu_e2e_counters_show_exactly_the_injected_faults(faults_on_vcan):
    run, offline, _, _ = faults_on_vcan
    nodes, off = run.nodes(), offline.nodes()
    for ecu in ("ecu1", "ecu2"):
        e2e = nodes[ecu]["e2e"]["SUP_MotorCmd"]
        assert e2e["WRONGCRC"] == CORRUPTED
        assert e2e["LOST_FRAMES"] == DROPPED  # the alive counter skipped exactly the dropped frames
        assert e2e["TIMEOUT"] == 0  # 5 ticks < the ECUs' 10-tick command timeout
        assert e2e["REPEATED"] == 0
        assert e2e == off[ecu]["e2e"]["SUP_MotorCmd"]


def test_lockstep_on_vcan_with_frame_faults_equals_offline_byte_for_byte(faults_on_vcan):
    run, offline, _, _ = faults_on_vcan
    assert (run.path / "trace.csv").read_bytes() == (offline.path / "trace.csv").read_bytes()
    nodes = run.nodes()
    for name in ("plant", "ecu1", "ecu2", "supervisor"):
        assert nodes[name]["lockstep_unscheduled_timeouts"] == 0, name  # no wall-clock wait decided
        assert nodes[name]["late_or_missing"] == offline.nodes()[name]["late_or_missing"], name


def test_dropped_and_corrupted_frames_are_on_the_segment_not_on_the_bus(faults_on_vcan):
    _, _, main_lines, segment_lines = faults_on_vcan
    from emulator.protocol import Protocol, p01_crc_ok

    proto = Protocol.load()
    cmd_id, data_id = proto.frame_id("SUP_MotorCmd"), proto.data_id("SUP_MotorCmd")

    def commands(lines):
        return [data for frame_id, data, _ in map(frame_of, lines) if frame_id == cmd_id]

    on_segment, on_main = commands(segment_lines), commands(main_lines)
    assert len(on_segment) - len(on_main) == DROPPED
    assert sum(not p01_crc_ok(d, data_id) for d in on_segment) == 0
    assert sum(not p01_crc_ok(d, data_id) for d in on_main) == CORRUPTED
    assert not any("Unknown frame id" in line for line in cantools_decode(main_lines))
