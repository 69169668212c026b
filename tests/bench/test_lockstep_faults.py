"""Lockstep under modelled faults equals `sbw-hil offline` byte for byte, and never waits for the wall clock.

The fault schedule (emulator.runner.fault_schedule) tells every lockstep host which frames the scenario
removes: a killed or frozen ECU's, a dropped or delayed frame, a corrupted or repeated one (whose stand-in
is waited for). Each run here must (a) give offline's trace.csv and, per message, offline's can.log
payloads, (b) never have run into the wall-clock timeout (`lockstep_unscheduled_timeouts` == 0): with
`bench.lockstep_timeout_s` at 60 s, one such wait would also show as a run of a minute.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from emulator.cli import main
from emulator.runner.fault_schedule import Arrival, FaultSchedule
from emulator.scenario import load as load_scenario
from tests.bench.conftest import REPO
from tests.bench.test_two_rates import E3, _per_id
from tests.cli import SINGLE_RATE_SETTING, netns_available

KILL_SCENARIO = str(REPO / "scenarios" / "faults" / "ecu_kill.toml")
LOSS_SCENARIO = str(REPO / "scenarios" / "faults" / "frame_loss.toml")
#: any unscheduled wait would last this long: the test would take minutes instead of seconds
GENEROUS_TIMEOUT = "bench.lockstep_timeout_s=60"

SINGLE_RATE = {
    "ecu_kill": (KILL_SCENARIO, 'faults=[{t=0.15,kind="node_kill",node="ecu2"}]'),
    "ecu_freeze": (KILL_SCENARIO, 'faults=[{t=0.15,kind="node_freeze",node="ecu2",duration_s=0.03}]'),
    # a stand-in right after a dropped frame: the receiver files it one tick early (it cannot see the drop),
    # and a repeat after a drop repeats what the gateway last forwarded, not the dropped frame
    "drop_then_corrupt": (
        LOSS_SCENARIO,
        'faults=[{t=0.12,kind="frame_drop",message="SUP_MotorCmd",duration_s=0.003},'
        '{t=0.1235,kind="frame_corrupt",message="SUP_MotorCmd",duration_s=0.0}]',
    ),
    "drop_then_repeat": (
        LOSS_SCENARIO,
        'faults=[{t=0.12,kind="frame_drop",message="SUP_MotorCmd",duration_s=0.0},'
        '{t=0.121,kind="frame_repeat",message="SUP_MotorCmd",duration_s=0.0}]',
    ),
    # a second, shorter freeze inside the first does not shorten it (offline took the last one's end)
    "ecu_freeze_overlapping": (
        KILL_SCENARIO,
        'faults=[{t=0.1,kind="node_freeze",node="ecu2",duration_s=0.05},'
        '{t=0.11,kind="node_freeze",node="ecu2",duration_s=0.005}]',
    ),
    "sup_frame_faults": (
        LOSS_SCENARIO,
        "faults=["
        '{t=0.12,kind="frame_drop",message="SUP_MotorCmd",duration_s=0.003},'
        '{t=0.14,kind="frame_delay",message="SUP_MotorCmd",duration_s=0.002,delay_ticks=3},'
        '{t=0.16,kind="frame_corrupt",message="SUP_MotorCmd",duration_s=0.0},'
        '{t=0.17,kind="frame_repeat",message="SUP_MotorCmd",duration_s=0.002}]',
    ),
}
TWO_RATE = {
    "frozen_ecu": 'faults=[{t=0.02,kind="node_freeze",node="ecu2",duration_s=0.006}]',
    # 5 ms of ECU2 duty frames (100 io periods) and 5 consecutive sense frames of motor 1
    "io_frame_loss": 'faults=[{t=0.03,kind="frame_drop",message="ECU2_Duty",duration_s=0.005},'
    '{t=0.04,kind="frame_drop",message="PLANT_M1_Sense",duration_s=0.0002}]',
}


def _run(
    command: str, out, scenario: str, *sets: str, bus: str | None = None, clock: str | None = None
) -> None:
    args = [command, scenario, "--out", str(out), "--no-figures", "--quiet"]
    if bus is not None:
        args += ["--bus", bus]
    if clock is not None:
        args += ["--clock", clock]
    for item in sets:
        args += ["--set", item]
    assert main(args) == 0


def _nodes(run_dir) -> dict:
    return {n["name"]: n for n in json.loads((run_dir / "nodes.json").read_text())}


def _assert_lockstep_equals_offline(tmp_path, scenario: str, bus: str, *sets: str) -> dict:
    _run("offline", tmp_path / "off", scenario, *sets)
    _run("run", tmp_path / "lock", scenario, GENEROUS_TIMEOUT, *sets, bus=bus)
    off, lock = tmp_path / "off", tmp_path / "lock"
    assert (lock / "trace.csv").read_bytes() == (off / "trace.csv").read_bytes()
    assert _per_id(lock) == _per_id(off)
    nodes = _nodes(lock)
    for name in ("plant", "ecu1", "ecu2", "supervisor"):
        if not nodes[name].get("killed_on_purpose"):
            assert nodes[name]["lockstep_unscheduled_timeouts"] == 0, name
    offline_nodes = _nodes(off)
    for name in ("ecu1", "ecu2", "supervisor"):  # the same inputs noted missing, at once, as offline
        assert nodes[name]["late_or_missing"] == offline_nodes[name]["late_or_missing"], name
    return nodes


@pytest.mark.slow
@pytest.mark.parametrize("bus", ["virtual", "local"])
@pytest.mark.parametrize("case", sorted(SINGLE_RATE))
def test_single_rate_lockstep_with_modelled_faults_equals_offline(tmp_path, case, bus):
    scenario, faults = SINGLE_RATE[case]
    nodes = _assert_lockstep_equals_offline(
        tmp_path, scenario, f"{bus}:lockdet-{case}", "duration_s=0.22", faults, SINGLE_RATE_SETTING
    )
    if case == "ecu_kill":
        assert nodes["ecu2"]["killed_on_purpose"] is True
    if case == "sup_frame_faults":
        gateway = nodes["gateway"]
        assert (gateway["dropped"], gateway["delayed"], gateway["corrupted"], gateway["repeated"]) == (
            4,
            3,
            1,
            3,
        )


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(TWO_RATE))
def test_two_rate_lockstep_with_modelled_faults_equals_offline(tmp_path, case):
    sets = ("controller=pi", "duration_s=0.05", "ecu.current_loop_hz=20000", TWO_RATE[case])
    nodes = _assert_lockstep_equals_offline(tmp_path, E3, f"virtual:lockdet-{case}", *sets)
    assert nodes["plant"]["io_link"]["io_periods"] == 1000
    if case == "frozen_ecu":  # 6 ticks of 20 io periods not run, the rest run
        assert nodes["ecu2"]["io_periods_run"] == 1000 - 6 * 20
        assert nodes["ecu1"]["io_periods_run"] == 1000
        # the duty frame after the 6 ms gap carries a valid CRC: its tag is no bad tag
        assert nodes["plant"]["bad_tag"] == 0


def test_the_schedule_knows_which_frames_a_scenario_removes():
    from emulator.protocol import Protocol

    scen = load_scenario(
        LOSS_SCENARIO,
        overrides=[
            "faults=["
            '{t=0.1,kind="frame_drop",message="SUP_MotorCmd",duration_s=0.002},'
            '{t=0.2,kind="frame_corrupt",message="SUP_MotorCmd",duration_s=0.0},'
            '{t=0.25,kind="frame_delay",message="SUP_MotorCmd",duration_s=0.0,delay_ticks=4},'
            '{t=0.3,kind="node_kill",node="ecu2"},'
            '{t=0.05,kind="node_freeze",node="ecu1",duration_s=0.0104}]'
        ],
    )
    schedule = FaultSchedule.from_scenario(Protocol.load(), scen)
    arrival = schedule.arrival
    assert [arrival("SUP_MotorCmd", k) for k in (99, 100, 102, 103)] == [
        Arrival.COMES,
        Arrival.ABSENT,
        Arrival.ABSENT,
        Arrival.COMES,
    ]
    assert arrival("SUP_MotorCmd", 200) is Arrival.STAND_IN and arrival("SUP_MotorCmd", 201) is Arrival.COMES
    assert arrival("SUP_MotorCmd", 250) is Arrival.ABSENT
    assert schedule.delayed["SUP_MotorCmd"] == [(250, 254)]
    assert schedule.late_frames(["SUP_MotorCmd"], 1) == {255: [("SUP_MotorCmd", 250)]}
    assert arrival("ECU2_Status", 299) is Arrival.COMES and arrival("ECU2_Status", 300) is Arrival.ABSENT
    # frozen at tick 50 for round(10.4) = 10 ticks: offline's rounding
    assert [arrival("ECU1_Status", k) for k in (49, 50, 59, 60)] == [
        Arrival.COMES,
        Arrival.ABSENT,
        Arrival.ABSENT,
        Arrival.COMES,
    ]


@pytest.mark.slow
@pytest.mark.skipif(not netns_available(), reason="no private network namespace for udp_multicast (root)")
@pytest.mark.parametrize("case", ["ecu_kill", "ecu_freeze", "sup_frame_faults"])
def test_lockstep_on_processes_with_modelled_faults_equals_offline(tmp_path, case):
    """Every node its own OS process (udp_multicast inside a private network namespace): the killed ECU
    SIGKILLs itself before its kill tick, the frozen one skips its ticks, the frame faults go through the
    injector process's gateway; the run equals offline's."""
    scenario, faults = SINGLE_RATE[case]
    sets = ["--set", "duration_s=0.22", "--set", faults, "--set", SINGLE_RATE_SETTING]
    _run("offline", tmp_path / "off", scenario, "duration_s=0.22", faults, SINGLE_RATE_SETTING)
    lock = tmp_path / "lock"
    proc = subprocess.run(
        [str(REPO / "scripts/netns-run"), "--", sys.executable, "-m", "emulator", "run", scenario]
        + ["--bus", "udp_multicast:239.74.163.3", "--out", str(lock), "--no-figures", "--quiet"]
        + ["--set", GENEROUS_TIMEOUT, *sets],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    assert (lock / "trace.csv").read_bytes() == (tmp_path / "off" / "trace.csv").read_bytes()
    # can.log is not compared here: the recorder (niced, its own process) reads udp_multicast datagrams, which
    # the kernel drops when its socket buffer overflows on a loaded machine (seen once in about 12 runs: ticks
    # 199-206 of every message missing from can.log, the nodes' own traffic intact, the trace equal); the
    # frames themselves are compared on virtual and local above and on vcan in tests/socketcan
    nodes, offline_nodes = _nodes(lock), _nodes(tmp_path / "off")
    assert all(n.get("lockstep_unscheduled_timeouts", 0) == 0 for n in nodes.values())
    for name in ("ecu1", "supervisor"):
        assert nodes[name]["late_or_missing"] == offline_nodes[name]["late_or_missing"], name
        assert nodes[name]["e2e"] == offline_nodes[name]["e2e"], name
    if case == "ecu_kill":
        assert nodes["ecu2"]["killed_on_purpose"] is True and nodes["ecu2"]["exit_status"] == -9


@pytest.mark.slow
def test_realtime_keeps_the_real_kill_when_the_injector_sees_its_tick(tmp_path):
    """Realtime has no fault schedule: the injector stops the victim's thread when it sees PLANT_Tick(150)
    by wall clock (the ECU ran about 150 ticks, not a scheduled number), no lockstep counters appear."""
    _run(
        "run",
        tmp_path / "rt",
        KILL_SCENARIO,
        "duration_s=0.3",
        'faults=[{t=0.15,kind="node_kill",node="ecu2"}]',
        SINGLE_RATE_SETTING,  # kill semantics, not the realtime io link (tests/bench/test_two_rates.py)
        bus="virtual:lockdet-realtime-kill",
        clock="realtime",
    )
    nodes = _nodes(tmp_path / "rt")
    assert nodes["injector"]["node_faults_executed"] == [{"tick": 150, "kind": "node_kill", "node": "ecu2"}]
    assert nodes["ecu2"]["killed_on_purpose"] is True and "killed_at_tick" not in nodes["ecu2"]
    assert 0 < nodes["ecu2"]["ticks_run"] < 160 and nodes["ecu1"]["ticks_run"] > nodes["ecu2"]["ticks_run"]
    assert all("lockstep_unscheduled_timeouts" not in n for n in nodes.values())
