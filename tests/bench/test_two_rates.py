"""The two-rate bench (docs/design.md, "Two rates"): the CAN cycle tick_s and the current loop at
`ecu.current_loop_hz` on the io segment.

The golden hash below is the demo's trace.csv (0.45 s: load step, gate fault at 0.4 s and its detection)
from the single-rate bench as it was before two rates existed (main at aa4867a: the detector rework, the overcurrent
trip and its oc_trip column merged; the fast frame path's branch gives the same bytes); regenerate it only on purpose (a change that is meant to move the
single-rate results), with
    sbw-hil offline scenarios/demo.toml --set duration_s=0.45 --out DIR && sha256sum DIR/trace.csv
"""

from __future__ import annotations

import hashlib
import json
import math

import can
import e2e.p01
import pytest

from emulator.cli import main
from emulator.metrics import read_trace
from emulator.protocol import Protocol
from tests.bench.conftest import REPO

SINGLE_RATE_DEMO_0_45S_SHA256 = "cd27671c7259e525224f5069e0d49d0c34a3e3cf29989c46abcc16bfe5ba321f"
DEMO = str(REPO / "scenarios" / "demo.toml")
E3 = str(REPO / "scenarios" / "paper" / "e3_fault_early.toml")


def offline(out, scenario: str, *sets: str) -> int:
    args = ["offline", scenario, "--out", str(out), "--no-figures", "--quiet"]
    for item in sets:
        args += ["--set", item]
    return main(args)


def test_single_rate_demo_trace_is_byte_identical_to_the_bench_before_two_rates(tmp_path):
    assert offline(tmp_path, DEMO, "duration_s=0.45", "ecu.current_loop_hz=1000") == 0
    digest = hashlib.sha256((tmp_path / "trace.csv").read_bytes()).hexdigest()
    assert digest == SINGLE_RATE_DEMO_0_45S_SHA256


@pytest.fixture(scope="module")
def e3_20khz(tmp_path_factory):
    out = tmp_path_factory.mktemp("e3_20khz")
    assert offline(out, E3, "controller=pi", "duration_s=0.08", "ecu.current_loop_hz=20000") == 0
    return out


def _frames(run_dir):
    """(stamp s, frame ID, payload) of every can.log line."""
    for msg in can.LogReader(run_dir / "can.log"):
        yield msg.timestamp, msg.arbitration_id, bytes(msg.data)


def test_io_frames_run_at_the_current_loop_rate(e3_20khz):
    proto = Protocol.load()
    frames = list(_frames(e3_20khz))
    duty_frames = [(t, d) for t, i, d in frames if i == proto.frame_id("ECU1_Duty")]
    assert len(duty_frames) == pytest.approx(0.08 * 20000, rel=0.01)
    n_sense = sum(1 for _, i, _ in frames if i == proto.frame_id("PLANT_M1_Sense"))
    assert n_sense == pytest.approx(0.08 * 20000, rel=0.01)
    # stamped per io period, tagged with the io period index (mod 2^16), P01-protected, decodable
    stamps = sorted({t for t, _ in duty_frames})
    assert stamps[1] - stamps[0] == pytest.approx(5e-5, abs=2e-6)
    data_id = proto.data_id("ECU1_Duty")
    for j, (_, data) in enumerate(duty_frames[:200]):
        name, signals = proto.decode(proto.frame_id("ECU1_Duty"), data, strict=True)
        assert int(signals["Tick"]) == j
        assert e2e.p01.e2e_p01_check(bytearray(data), data_id, data_id_mode=e2e.p01.E2E_P01_DATAID_BOTH)
    # the CAN cycle is unchanged: one status and one trace row per tick
    n_status = sum(1 for _, i, _ in frames if i == proto.frame_id("ECU1_Status"))
    assert n_status == pytest.approx(80, abs=1)
    trace = read_trace(e3_20khz / "trace.csv")
    assert len(trace["t"]) == 80
    assert trace["t"][1] - trace["t"][0] == pytest.approx(1e-3)
    assert all(math.isfinite(v) for v in trace["m1_iq"])


def test_two_rate_offline_is_deterministic(e3_20khz, tmp_path):
    assert offline(tmp_path, E3, "controller=pi", "duration_s=0.08", "ecu.current_loop_hz=20000") == 0
    assert (tmp_path / "trace.csv").read_bytes() == (e3_20khz / "trace.csv").read_bytes()
    assert (tmp_path / "can.log").read_bytes() == (e3_20khz / "can.log").read_bytes()


def test_a_faster_current_loop_tracks_its_reference_more_closely(e3_20khz, tmp_path):
    assert offline(tmp_path, E3, "controller=pi", "duration_s=0.08", "ecu.current_loop_hz=1000") == 0
    slow, fast = read_trace(tmp_path / "trace.csv"), read_trace(e3_20khz / "trace.csv")

    def tracking_error(tr):
        rows = [k for k, t in enumerate(tr["t"]) if t >= 0.03]
        return math.sqrt(sum((tr["m2_iq"][k] - tr["m2_iq_ref"][k]) ** 2 for k in rows) / len(rows))

    assert tracking_error(fast) < 0.5 * tracking_error(slow)


def test_dropped_duty_frames_are_held_counted_and_trip_the_watchdog(tmp_path):
    assert (
        offline(
            tmp_path,
            E3,
            "controller=pi",
            "duration_s=0.06",
            "ecu.current_loop_hz=20000",
            'faults=[{t = 0.03, kind = "frame_drop", message = "ECU2_Duty", duration_s = 0.005}]',
        )
        == 0
    )
    plant = next(n for n in json.loads((tmp_path / "nodes.json").read_text()) if n["name"] == "plant")
    assert plant["watchdog_trips"]["2"] == 1 and plant["watchdog_trips"]["1"] == 0
    assert plant["e2e"]["ECU2_Duty"] != plant["e2e"]["ECU1_Duty"]  # the gap shows in motor 2's E2E counts
    trace = read_trace(tmp_path / "trace.csv")
    assert all(math.isfinite(v) for v in trace["m2_iq"])


#: the messages of the start-up handshake (the clock's waiting ticks, the hellos with their own E2E counters,
#: the injector's arming frames FI_GateFault / FI_FaultNotice, sent again on every waiting tick): a bus has as
#: many as start-up timing makes, offline has none of the waiting ones, so they are not compared
HANDSHAKE_IDS = {0x0A0, 0x100, 0x110, 0x701, 0x702, 0x703, 0x705}


def lockstep(out, bus: str, scenario: str, *sets: str) -> int:
    args = ["run", scenario, "--bus", bus, "--out", str(out), "--no-figures", "--quiet"]
    for item in sets:
        args += ["--set", item]
    return main(args)


def _per_id(run_dir) -> dict[int, list[bytes]]:
    """Every message's payloads in can.log, in order (the global interleaving of two senders on a bus
    depends on scheduling; each sender's order does not)."""
    out: dict[int, list[bytes]] = {}
    for _, frame_id, data in _frames(run_dir):
        if frame_id not in HANDSHAKE_IDS:
            out.setdefault(frame_id, []).append(data)
    return out


def _nodes(run_dir) -> dict:
    return {n["name"]: n for n in json.loads((run_dir / "nodes.json").read_text())}


@pytest.mark.parametrize("bus", ["virtual:two-rate-lockstep", "local:two-rate-lockstep"])
def test_two_rate_lockstep_equals_offline_byte_for_byte(e3_20khz, tmp_path, bus):
    out = tmp_path / "run"
    assert lockstep(out, bus, E3, "controller=pi", "duration_s=0.08", "ecu.current_loop_hz=20000") == 0
    assert (out / "trace.csv").read_bytes() == (e3_20khz / "trace.csv").read_bytes()
    assert _per_id(out) == _per_id(e3_20khz)
    nodes = _nodes(out)
    for name in ("ecu1", "ecu2", "supervisor", "plant"):
        assert nodes[name]["late_or_missing"] == {}, name  # every io period waited for, never timed out
    assert nodes["ecu1"]["io_periods_run"] == 1600
    link = nodes["plant"]["io_link"]
    assert link["io_periods"] == 1600 and link["current_loop_hz_run"] == pytest.approx(20000)
    assert link["clock"] == "lockstep" and link["realtime_factor"] > 0
    report = (out / "report.md").read_text()
    assert "20000 Hz" in report


IO_FRAME_FAULTS = (
    'faults=[{t = 0.03, kind = "frame_drop", message = "ECU2_Duty", duration_s = 0.0},'
    ' {t = 0.035, kind = "frame_corrupt", message = "ECU1_Duty", duration_s = 0.0},'
    ' {t = 0.04, kind = "frame_drop", message = "PLANT_M1_Sense", duration_s = 0.0}]'
)


def test_io_frame_faults_in_lockstep_equal_offline(tmp_path):
    """A dropped duty frame, a corrupted one and a dropped sense frame (one each, through the injector's
    gateway on a bus): held and counted, the run equal to offline's."""
    sets = ("controller=pi", "duration_s=0.05", "ecu.current_loop_hz=20000", IO_FRAME_FAULTS)
    assert offline(tmp_path / "off", E3, *sets) == 0
    assert lockstep(tmp_path / "lock", "virtual:two-rate-faults", E3, *sets) == 0
    off, lock = tmp_path / "off", tmp_path / "lock"
    assert (lock / "trace.csv").read_bytes() == (off / "trace.csv").read_bytes()
    nodes = _nodes(lock)
    assert nodes["gateway"]["dropped"] == 2 and nodes["gateway"]["corrupted"] == 1
    assert nodes["ecu1"]["sensor_holds"] == 1 and nodes["ecu2"]["sensor_holds"] == 0
    assert nodes["plant"]["e2e"]["ECU1_Duty"]["WRONGCRC"] == 1
    assert nodes["plant"]["late_or_missing"] == {}  # a later frame came: the lost one was held, not awaited
    assert nodes["plant"]["e2e"] == _nodes(off)["plant"]["e2e"]


#: every kind of wire fault on the duty lines: each takes the plant's general receive path for its frames
DUTY_WIRE_FAULTS = (
    'faults=[{t = 0.02, kind = "frame_drop", message = "ECU2_Duty", duration_s = 0.0},'
    ' {t = 0.025, kind = "frame_corrupt", message = "ECU1_Duty", duration_s = 0.002},'
    ' {t = 0.035, kind = "frame_delay", message = "ECU1_Duty", duration_s = 0.003, delay_ticks = 2},'
    ' {t = 0.045, kind = "frame_drop", message = "ECU2_Duty", duration_s = 0.01},'
    ' {t = 0.07, kind = "frame_repeat", message = "ECU1_Duty", duration_s = 0.002}]'
)


def test_the_plants_compiled_duty_receive_equals_its_general_path_under_duty_faults(tmp_path, monkeypatch):
    """The plant's duty frames decoded and sequence-checked in one compiled call
    (`plant_kernel.duty_values`) give the bytes and the E2E counts, watchdog trips and E2E states of the
    receiver's general path (the kernel made to refuse every frame), with dropped, corrupted, delayed and
    repeated duty frames."""
    from emulator.nodes import plant_kernel

    sets = ("controller=pi", "duration_s=0.08", "ecu.current_loop_hz=20000", DUTY_WIRE_FAULTS)
    assert offline(tmp_path / "kernel", E3, *sets) == 0
    monkeypatch.setattr(plant_kernel, "duty_values", lambda *_: (False, 0, 0, 0, 0, 0.0, 0.0, 0.0))
    assert offline(tmp_path / "general", E3, *sets) == 0
    kernel, general = tmp_path / "kernel", tmp_path / "general"
    for name in ("trace.csv", "can.log"):
        assert (kernel / name).read_bytes() == (general / name).read_bytes()
    plant, general_plant = _nodes(kernel)["plant"], _nodes(general)["plant"]
    counts = plant["e2e"]
    assert counts == general_plant["e2e"]
    assert plant["watchdog_trips"] == general_plant["watchdog_trips"] == {"1": 0, "2": 1}
    for kind in ("WRONGCRC", "REPEATED", "WRONGSEQUENCE"):
        assert counts["ECU1_Duty"][kind] > 0, kind
    assert counts["ECU2_Duty"]["TIMEOUT"] == 1 and counts["ECU2_Duty"]["OKSOMELOST"] > 0


def _faulted_lockstep(out, channel: str, fault: str, timeout_s: float) -> dict:
    """0.05 s of e3 at 20 kHz in lockstep on `virtual:CHANNEL` with one fault table entry; nodes.json.
    `timeout_s`: the wall-clock timeout, short: a scheduled fault must never wait for it."""
    sets = (
        "controller=pi",
        "duration_s=0.05",
        "ecu.current_loop_hz=20000",
        f"bench.lockstep_timeout_s={timeout_s}",
    )
    assert lockstep(out, f"virtual:{channel}", E3, *sets, f"faults=[{fault}]") == 0
    return _nodes(out)


def test_a_duty_gap_on_the_bus_trips_the_watchdog_in_physical_time_without_a_hang(tmp_path):
    gap = '{t = 0.03, kind = "frame_drop", message = "ECU2_Duty", duration_s = 0.005}'
    nodes = _faulted_lockstep(tmp_path, "two-rate-gap", gap, 0.25)
    plant = nodes["plant"]
    assert plant["watchdog_trips"] == {"1": 0, "2": 1}
    # the schedule says which duty frames the gateway drops: never waited for, never a timeout
    assert plant["late_or_missing"] == {} and plant["lockstep_unscheduled_timeouts"] == 0
    assert nodes["gateway"]["dropped"] == 101  # [0.03 s, 0.035 s] inclusive of 20 kHz duty frames
    assert plant["io_link"]["io_periods"] == 1000
    trace = read_trace(tmp_path / "trace.csv")
    assert len(trace["t"]) == 50 and all(math.isfinite(v) for v in trace["m2_iq"])


def test_a_killed_ecu_does_not_stall_the_two_rate_bench(tmp_path):
    nodes = _faulted_lockstep(
        tmp_path, "two-rate-kill", '{t = 0.02, kind = "node_kill", node = "ecu2"}', 0.25
    )
    assert nodes["ecu2"]["killed_on_purpose"] is True
    plant = nodes["plant"]
    assert plant["watchdog_trips"] == {"1": 0, "2": 1}
    assert plant["late_or_missing"] == {} and plant["lockstep_unscheduled_timeouts"] == 0  # scheduled
    assert plant["io_link"]["io_periods"] == 1000
    assert nodes["ecu1"]["io_periods_run"] == 1000
    assert nodes["ecu2"]["killed_at_tick"] == 20 and nodes["ecu2"]["io_periods_run"] == 20 * 20


def test_a_frozen_ecu_skips_its_ticks_from_the_schedule_without_a_timeout(tmp_path):
    freeze = '{t = 0.02, kind = "node_freeze", node = "ecu2", duration_s = 0.6}'
    nodes = _faulted_lockstep(tmp_path, "two-rate-freeze", freeze, 0.5)
    plant = nodes["plant"]
    assert plant["late_or_missing"] == {} and plant["lockstep_unscheduled_timeouts"] == 0
    assert plant["io_link"]["io_periods"] == 1000
    # frozen from tick 20 past the run's end: ECU2 ran the 20 ticks before (20 io periods each), then none
    assert nodes["ecu2"]["io_periods_run"] == 20 * 20
    assert nodes["ecu1"]["io_periods_run"] == 1000 and nodes["ecu1"]["lockstep_unscheduled_timeouts"] == 0


def test_the_sbw_bench_fixture_runs_a_two_rate_scenario(sbw_bench):
    run = sbw_bench(E3, set=["controller=pi", "duration_s=0.03", "ecu.current_loop_hz=20000"]).run()
    assert run.node("plant")["io_link"]["io_periods"] == 600
    duties = run.signal("ECU1_Duty", "Tick")
    assert len(duties) == 600 and [int(v) for _, v in duties[:3]] == [0, 1, 2]
    assert len(run.trace["t"]) == 30


@pytest.mark.parametrize("hz", ["1500", "-1000", "1e7"])
def test_a_current_loop_rate_that_is_not_a_whole_multiple_of_the_can_rate_is_refused(tmp_path, capsys, hz):
    assert offline(tmp_path / "r", DEMO, f"ecu.current_loop_hz={hz}") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "current_loop_hz" in err[0]


@pytest.mark.parametrize(
    ("tables", "expected_hz"),
    [
        ({}, 20000.0),  # the PWM rate of [inverter] pwm_hz's default
        ({"inverter": {"pwm_hz": 10000.0}}, 10000.0),
        ({"inverter": {"pwm_hz": 16500.0}}, 17000.0),  # the nearest whole multiple of the 1 kHz CAN rate
        ({"inverter": {"pwm_hz": 17400.0}}, 17000.0),
        ({"inverter": {"pwm_hz": 300.0}}, 1000.0),  # never below the CAN rate
        ({"tick_s": 5e-5}, 20000.0),  # a 20 kHz CAN tick: one io period per tick
        ({"tick_s": 0.002, "inverter": {"pwm_hz": 150000.0}}, 100000.0),  # capped at 200 io periods per tick
        ({"ecu": {"current_loop_hz": 1000.0}}, 1000.0),  # the single-rate bench, asked for
    ],
)
def test_the_current_loop_runs_at_the_pwm_rate_by_default(tables, expected_hz):
    from emulator import scenario as scenario_mod

    loaded = scenario_mod.validate({"name": "t", **tables})
    assert loaded.ecu.current_loop_hz == expected_hz
    assert loaded.data["ecu"]["current_loop_hz"] == expected_hz  # scenario.toml shows the resolved rate


def test_e3_at_the_default_rate_logs_one_duty_frame_per_pwm_period(tmp_path):
    """Issue acceptance: `sbw-hil offline e3 --set controller=pi` with no rate given: duration x 20 kHz
    ECU1_Duty frames in can.log (here 0.02 s)."""
    assert offline(tmp_path, E3, "controller=pi", "duration_s=0.02") == 0
    proto = Protocol.load()
    n_duty = sum(1 for _, i, _ in _frames(tmp_path) if i == proto.frame_id("ECU1_Duty"))
    assert n_duty == pytest.approx(0.02 * 20000, rel=0.01)


@pytest.mark.parametrize(
    ("cost_us", "chosen_hz"), [(10.0, 20000.0), (100.0, 5000.0), (400.0, 1000.0), (5000.0, 1000.0)]
)
def test_the_realtime_io_rate_is_the_highest_that_fits_a_can_tick(cost_us, chosen_hz):
    from emulator import scenario as scenario_mod
    from emulator.runner.io_rate import choose_io_rate

    scen = scenario_mod.load(E3, ["ecu.current_loop_hz=20000"])
    choice = choose_io_rate(scen, cost_s=cost_us * 1e-6)
    assert (choice.asked_hz, choice.chosen_hz) == (20000.0, chosen_hz)
    assert choice.reduced == (chosen_hz < 20000.0)


def test_a_realtime_two_rate_run_states_the_io_rate_asked_chosen_and_run(tmp_path, capsys):
    out = tmp_path / "rt"
    args = ["run", E3, "--bus", "virtual:two-rate-rt", "--clock", "realtime", "--out", str(out), "--quiet"]
    sets = ["controller=pi", "duration_s=0.02", "ecu.current_loop_hz=20000"]
    assert main([*args, "--no-figures", *[a for s in sets for a in ("--set", s)]]) == 0
    link = _nodes(out)["plant"]["io_link"]
    assert link["current_loop_hz_asked"] == 20000.0
    chosen = link["current_loop_hz_chosen"]
    assert 1000.0 <= chosen <= 20000.0 and link["calibration_us_per_io_period"] > 0
    err = [line for line in capsys.readouterr().err.splitlines() if "realtime: the io link" in line]
    assert len(err) == (1 if chosen < 20000.0 else 0)
    assert f"current_loop_hz = {chosen}" in (out / "scenario.toml").read_text()  # the rate of this run
    assert "Io link (current loop)" in (out / "report.md").read_text()


def test_the_realtime_plant_runs_every_io_period_on_its_deadline_and_measures_the_rate(tmp_path):
    """The plant host's realtime io link itself (no calibration: the runner is called directly at 4 kHz)."""
    from emulator import scenario as scenario_mod
    from emulator.runner.busspec import BusSpec
    from emulator.runner.threads import run_threads

    scen = scenario_mod.load(
        E3, ["controller=pi", "duration_s=0.02", "ecu.current_loop_hz=4000", "clock=realtime"]
    )
    records = {
        r.name: r.as_json() for r in run_threads(scen, BusSpec("virtual", "two-rate-rt-io"), True, tmp_path)
    }
    link = records["plant"]["io_link"]
    assert link["clock"] == "realtime" and link["io_periods"] == 80
    assert 0 < link["current_loop_hz_run"] <= 4000 * 1.05
    assert (
        link["io_deadline_misses"] is not None
        and link["io_lateness_us"]["max"] >= link["io_lateness_us"]["p50"]
    )
    assert records["ecu1"]["io_periods_run"] + records["ecu1"]["io_periods_skipped"] <= 80
    # an ECU that falls behind passes io periods over, never a tick's first one: one status per tick it ran.
    # How many of the 20 ticks it reaches is timing: a loaded clean-clone CI run saw 16 (the bench stops at
    # its last tick, realtime, before a late ECU has caught up), a quiet machine 19-20
    statuses = [1 for _, i, _ in _frames(tmp_path) if i == Protocol.load().frame_id("ECU1_Status")]
    assert len(statuses) == records["ecu1"]["ticks_run"] >= 10
