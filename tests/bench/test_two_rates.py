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
    assert offline(tmp_path, E3, "controller=pi", "duration_s=0.08") == 0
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


def test_bus_runs_refuse_two_rates_with_one_line(tmp_path, capsys):
    args = ["run", DEMO, "--bus", "virtual:two-rate", "--out", str(tmp_path / "r")]
    code = main([*args, "--set", "ecu.current_loop_hz=20000"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "offline" in err[0]


@pytest.mark.parametrize("hz", ["1500", "-1000", "1e7"])
def test_a_current_loop_rate_that_is_not_a_whole_multiple_of_the_can_rate_is_refused(tmp_path, capsys, hz):
    assert offline(tmp_path / "r", DEMO, f"ecu.current_loop_hz={hz}") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "current_loop_hz" in err[0]
