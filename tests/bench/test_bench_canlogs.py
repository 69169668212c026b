"""Where CAN engineers live: BLF/ASC/MF4 copies of a run, heartbeats, replay by bench tick, stand-in nodes
made with python-can and cantools."""

from __future__ import annotations

import json
from pathlib import Path

import can
import numpy as np
import pytest

from emulator.cli import main
from emulator.nodes.canlog import read_log
from emulator.protocol import Protocol, e2e_bus, e2e_modifier
from tests.cli import SINGLE_RATE, SINGLE_RATE_SETTING

REPO = Path(__file__).resolve().parents[2]
DEMO = str(REPO / "scenarios" / "demo.toml")
HELLOS = ("PLANT_Hello", "ECU1_Hello", "ECU2_Hello", "SUP_Hello", "FI_Hello")


def _frames(path: Path) -> list[tuple[int, bytes, bool, bool]]:
    return [(f.frame_id, f.data, f.is_fd, f.bitrate_switch) for f in read_log(path)]


@pytest.fixture(scope="module")
def demo_with_logs(tmp_path_factory) -> Path:
    """The demo (1 s) on python-can's virtual bus with every extra log format (single-rate: these tests are
    about the log formats and the replay, and the 20 kHz default writes 20x the io frames)."""
    out = tmp_path_factory.mktemp("canlogs") / "demo"
    args = [
        "run",
        DEMO,
        "--bus",
        "virtual:test-canlogs",
        "--out",
        str(out),
        "--no-figures",
        "--quiet",
        "--log",
        "demo.blf",
        "--log",
        "demo.asc",
        "--log",
        str(out / "demo.mf4"),
        "--log",
        "copy.log",
        *SINGLE_RATE,
    ]
    assert main(args) == 0
    return out


@pytest.mark.bench
def test_blf_asc_mf4_and_log_copies_equal_can_log_frame_for_frame(demo_with_logs):
    base = _frames(demo_with_logs / "can.log")
    assert len(base) > 10_000
    assert any(fd and brs for _, _, fd, brs in base) and any(not fd for _, _, fd, _ in base)
    for name in ("demo.blf", "demo.asc", "demo.mf4", "copy.log"):
        assert _frames(demo_with_logs / name) == base, name  # ID, data, FD, BRS, in order


@pytest.mark.bench
def test_the_mf4_opens_with_asammdf_and_decodes_with_the_dbc(demo_with_logs):
    asammdf = pytest.importorskip("asammdf")
    proto = Protocol.load()
    mdf = asammdf.MDF(str(demo_with_logs / "demo.mf4"))
    decoded = mdf.extract_bus_logging({"CAN": [(str(REPO / "dbc" / "sbw.dbc"), 0)]})
    mode = decoded.get("SUP_MotorCmd.Mode", raw=True)
    expected = [
        proto.codec("SUP_MotorCmd").decode(data)["Mode"]
        for frame_id, data, _, _ in _frames(demo_with_logs / "can.log")
        if frame_id == proto.frame_id("SUP_MotorCmd")
    ]
    assert len(mode.samples) == len(expected) == 1000
    assert list(mode.samples.astype(int)) == [int(m) for m in expected]  # dual, then single-ECU2
    assert set(expected) == {0, 2}
    assert decoded.get("SUP_MotorCmd.Mode").samples[-1] == b"single_ecu2"  # the DBC's value table
    iq = decoded.get("PLANT_M1_Sense.Ia")
    assert len(iq.samples) == 1000 and np.isfinite(iq.samples).all()


@pytest.mark.bench
def test_every_node_sends_its_heartbeat_every_100_ms(demo_with_logs):
    proto = Protocol.load()
    names = [proto.name_of(frame_id) for frame_id, _, _, _ in _frames(demo_with_logs / "can.log")]
    duration_s = 1.0
    for hello in HELLOS:
        assert abs(names.count(hello) - duration_s / 0.1) <= 1, hello


def test_offline_sends_the_same_heartbeats_at_the_same_ticks(tmp_path):
    """The offline runner's can.log has every node's hello at the ticks a bus run has them."""
    proto = Protocol.load()
    assert (
        main(["offline", DEMO, "--set", "duration_s=0.3", "--out", str(tmp_path), "--no-figures", "--quiet"])
        == 0
    )
    ticks: dict[str, list[int]] = {name: [] for name in HELLOS}
    tick = None
    for frame in read_log(tmp_path / "can.log"):
        name = proto.name_of(frame.frame_id)
        if name == "PLANT_Tick":
            tick = int(proto.codec(name).decode(frame.data)["Tick"])
        elif name in ticks:
            ticks[name].append(tick)
    assert ticks["PLANT_Hello"] == [0, 100, 200]
    for name in HELLOS[1:]:
        assert ticks[name] == [None, 100, 200], name  # the handshake answer, then every 100 ms


def test_a_log_format_that_loses_can_fd_is_refused_with_one_line(tmp_path, capsys):
    for bad in ("x.csv", "x.trc", "x.db", "x"):
        assert (
            main(["run", DEMO, "--bus", "virtual:t-bad-log", "--out", str(tmp_path / "r"), "--log", bad]) == 2
        )
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "CAN FD" in err[0], err
    assert not (tmp_path / "r").exists()


@pytest.mark.bench
def test_replaying_the_recorded_supervisor_reproduces_the_trace_byte_for_byte(demo_with_logs, sbw_bench):
    bench = sbw_bench(DEMO, set=[SINGLE_RATE_SETTING], external=["supervisor"]).start()
    status = main(
        [
            "node",
            "replay",
            "--log",
            str(demo_with_logs / "demo.blf"),
            "--as",
            "supervisor",
            "--scenario",
            DEMO,
            "--bus",
            str(bench.bus_spec),
            "--out",
            str(bench.run_dir),
            "--stats",
            str(bench.run_dir / "replay.json"),
        ]
    )
    run = bench.wait()
    assert status == 0
    assert (run.run_dir / "trace.csv").read_bytes() == (demo_with_logs / "trace.csv").read_bytes()
    ecu1 = run.node("ecu1")["e2e"]["SUP_MotorCmd"]
    assert ecu1["OK"] >= 998 and ecu1["WRONGCRC"] == ecu1["REPEATED"] == 0  # counters as recorded


@pytest.mark.bench
def test_replaying_a_recorded_ecu_on_the_two_rate_bench_reproduces_the_trace(tmp_path, sbw_bench):
    """An ECU at a 20 kHz current loop: its duty frames go out per io period, on the sense frame they
    answer, its status and heartbeat per CAN tick; the offline run's can.log replayed in place of ecu1
    gives offline's trace.csv byte for byte."""
    e3 = str(REPO / "scenarios" / "paper" / "e3_fault_early.toml")
    sets = ["controller=pi", "duration_s=0.04", "ecu.current_loop_hz=20000"]
    reference = tmp_path / "offline"
    argv = ["offline", e3, "--out", str(reference), "--no-figures", "--quiet"]
    assert main(argv + [item for s in sets for item in ("--set", s)]) == 0
    bench = sbw_bench(e3, set=sets, external=["ecu1"]).start()
    argv = ["node", "replay", "--log", str(reference / "can.log"), "--as", "ecu1", "--scenario", e3]
    argv += [item for s in sets for item in ("--set", s)]
    argv += [
        "--bus",
        str(bench.bus_spec),
        "--out",
        str(bench.run_dir),
        "--stats",
        str(tmp_path / "replay.json"),
    ]
    status = main(argv)
    run = bench.wait()
    assert status == 0
    assert (run.run_dir / "trace.csv").read_bytes() == (reference / "trace.csv").read_bytes()
    stats = json.loads((tmp_path / "replay.json").read_text())
    assert stats["frames_left"] == 0 and stats["frames_replayed"] >= 800 + 40  # 800 duty frames, 40 status


def test_replay_refuses_the_plant_and_a_log_without_the_node(tmp_path, capsys):
    log = tmp_path / "empty.log"
    log.write_text("(1.000000) vcan0 0A0#0000000000\n")
    assert (
        main(["node", "replay", "--log", str(log), "--as", "plant", "--scenario", DEMO, "--bus", "virtual:x"])
        == 2
    )
    assert (
        main(["node", "replay", "--log", str(log), "--as", "ecu1", "--scenario", DEMO, "--bus", "virtual:x"])
        == 2
    )
    assert main(["node", "replay", "--as", "ecu1", "--scenario", DEMO, "--bus", "virtual:x"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(line.startswith("sbw-hil: error: ") for line in err), err


# ------------------------------------------------------------------------------ stand-in supervisors
DEMAND_A = 4.0
#: rows after an overcurrent trip's tick in which the ECU may still show its demand (the sense frame that
#: reports the trip comes a tick later, and realtime threads run a tick or two behind)
TRIP_REACTION_TICKS = 3
#: the stand-ins send on wall time (python-can's cyclic thread), so the bench runs in realtime; the ECUs
#: hold a command for 200 ticks, because a realtime plant that fell behind on a loaded machine catches up
#: several ticks at once, faster than any wall-time sender; single-rate, so that the realtime plant keeps
#: up on a loaded 2-core machine (the stand-ins talk CAN at the CAN rate either way)
STAND_IN_SET = [
    SINGLE_RATE_SETTING,
    "duration_s=0.4",
    "faults=[]",
    "clock=realtime",
    "coupling=none",
    "ecu.command_timeout_ticks=200",
]


def _motor_cmd(proto: Protocol) -> can.Message:
    message = proto.message("SUP_MotorCmd")
    signals = {s.name: 0 for s in message.signals}
    signals.update(IqDemand1=DEMAND_A, IqDemand2=DEMAND_A)
    return can.Message(
        arbitration_id=message.frame_id,
        data=message.encode(signals),
        is_extended_id=False,
        is_fd=message.is_fd,
        bitrate_switch=message.is_fd,
    )


def _hello(proto: Protocol) -> can.Message:
    message = proto.message("SUP_Hello")
    data = message.encode({"SUP_Hello_CRC": 0, "SUP_Hello_Counter": 0, "NodeState": 1, "ProtocolVersion": 1})
    return can.Message(arbitration_id=message.frame_id, data=data, is_extended_id=False)


def _assert_driven_by_the_stand_in(run) -> None:
    """Every ECU took the stand-in's frames (P01 passed) and its demand as its own q reference while it drove
    the motor. A constant current demand with no angle loop is not a stable steering system, and a realtime
    bench of threads on this 2-core host misses its 1 ms deadlines (the plant applies duties several ticks
    old): the FOC then runs on stale duties until the gate driver's 80 A overcurrent comparator latches
    (physics, `overcurrent_trips` in nodes.json). From then on the ECU must hold its gates off (iq_ref 0):
    checked too. The demand is checked up to that trip, on at least 25 ticks (when the trip comes is
    timing: a CI run saw it 39 ticks after the first driven tick)."""
    for ecu in ("ecu1", "ecu2"):
        counts = run.node(ecu)["e2e"]["SUP_MotorCmd"]
        assert counts["WRONGCRC"] == 0 and counts["OK"] > 100, counts  # every frame passed P01
    trips = {t["motor"]: t["tick"] for t in run.node("plant").get("overcurrent_trips", [])}
    ticks = run.trace["tick"]
    for m in (1, 2):
        iq_ref = run.trace[f"m{m}_iq_ref"]
        driven = np.flatnonzero(np.abs(iq_ref) > 0)
        assert len(driven), f"motor {m}: the stand-in's demand never reached the ECU"
        end = trips.get(m, int(ticks[-1]) + 1)
        window = (ticks >= ticks[driven[0]]) & (
            ticks < end - 2
        )  # the trip's tick: the ECU reacts a tick later
        assert window.sum() >= 25, (m, trips)
        at_demand = np.abs(iq_ref[window] - DEMAND_A) < 0.02  # the stand-in's demand
        assert at_demand.mean() > 0.9, at_demand.mean()
        if m in trips:  # gates off from a few ticks after the driver's trip on (realtime: its sense frame
            # lags); not "the last 20 rows": a trip 13 ticks before the end failed that in a CI run
            after = ticks >= trips[m] + TRIP_REACTION_TICKS
            assert np.all(iq_ref[after] == 0.0), (m, trips[m], iq_ref[after])
    # (realtime threads on a loaded 2-core machine miss deadlines and the odd tick goes without a command,
    # so neither every tick nor how well iq tracks the demand is asserted here)


@pytest.mark.bench
def test_a_stand_in_supervisor_made_with_python_can_send_periodic_drives_the_bench(sbw_bench):
    """Not our node code: python-can's cyclic sender, with `e2e_modifier` putting counter and CRC in."""
    bench = sbw_bench(DEMO, set=STAND_IN_SET, external=["supervisor"])
    bus = bench.open_bus()
    proto = bench.protocol
    tasks = [
        bus.send_periodic(_motor_cmd(proto), 0.001, modifier_callback=e2e_modifier("SUP_MotorCmd")),
        bus.send_periodic(_hello(proto), 0.1, modifier_callback=e2e_modifier("SUP_Hello")),
    ]
    try:
        run = bench.run()
    finally:
        for task in tasks:
            task.stop()
    _assert_driven_by_the_stand_in(run)


@pytest.mark.bench
def test_a_stand_in_supervisor_made_with_a_cantools_tester_drives_the_bench(sbw_bench):
    """cantools' Tester sends the supervisor's periodic messages from their GenSigStartValue; `e2e_bus`
    protects each frame it sends."""
    import cantools
    from cantools.tester import Tester

    full = cantools.database.load_file(str(REPO / "dbc" / "sbw.dbc"))
    sup_only = cantools.database.can.Database(
        messages=[m for m in full.messages if m.senders == ["SUP"]], nodes=full.nodes, buses=full.buses
    )
    assert sorted(m.name for m in sup_only.messages) == ["SUP_Hello", "SUP_MotorCmd"]
    bench = sbw_bench(DEMO, set=STAND_IN_SET, external=["supervisor"])
    tester = Tester(None, sup_only, e2e_bus(bench.open_bus(), bench.protocol), bus_name="sbw")
    assert tester.messages["SUP_Hello"]["ProtocolVersion"] == 1  # the DBC's GenSigStartValue
    tester.messages["SUP_MotorCmd"].update({"IqDemand1": DEMAND_A, "IqDemand2": DEMAND_A})
    tester.start()
    try:
        run = bench.run()
    finally:
        tester.stop()
        tester._notifier.stop()  # the Tester has no public way to stop its reader before the bus closes
    _assert_driven_by_the_stand_in(run)
