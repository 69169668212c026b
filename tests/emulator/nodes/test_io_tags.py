"""Io frames on an unprotected line (PLANT_Mx_Sense has no CRC): a corrupted Tick is counted and the
sample held once, not filed thousands of io periods ahead (which held every later sample); a real jump
in the sequence (a long gap) resyncs after one frame."""

from __future__ import annotations

import json

from emulator.cli import main
from tests.bench.conftest import REPO

E3 = str(REPO / "scenarios" / "paper" / "e3_fault_early.toml")
TWO_RATE = ["controller=pi", "ecu.current_loop_hz=20000"]


def _ecu1(tmp_path, *sets: str) -> dict:
    argv = ["offline", E3, "--out", str(tmp_path), "--no-figures", "--quiet"]
    for item in (*TWO_RATE, *sets):
        argv += ["--set", item]
    assert main(argv) == 0
    nodes = json.loads((tmp_path / "nodes.json").read_text())
    return next(n for n in nodes if n["name"] == "ecu1")


def test_a_corrupted_sense_tick_costs_one_held_sample(tmp_path):
    # seed 23: the injector's seeded bit flip lands in the Tick field of that frame
    fault = '[{t=0.02, kind="frame_corrupt", message="PLANT_M1_Sense", duration_s=0.0}]'
    ecu1 = _ecu1(tmp_path, "duration_s=0.03", "seed=23", f"faults={fault}")
    assert ecu1["bad_tag"] == 1 and ecu1["sensor_holds"] == 1


def test_a_long_sense_gap_resyncs_after_one_frame(tmp_path):
    fault = '[{t=0.02, kind="frame_drop", message="PLANT_M1_Sense", duration_s=0.01}]'
    ecu1 = _ecu1(tmp_path, "duration_s=0.04", f"faults={fault}")
    # 201 io periods dropped (0.02 s .. 0.03 s inclusive), then the first frame after the gap (beyond the
    # window) is held too and the second one resyncs the sequence
    assert ecu1["bad_tag"] == 1 and ecu1["sensor_holds"] == 201 + 1


def test_a_frame_fault_on_plant_vehicle_acts_at_its_can_tick_on_the_two_rate_bench(tmp_path):
    """PLANT_Vehicle is on the io segment but goes once per CAN tick with a CAN-tick tag: a rule at
    0.02 s removes the frame of tick 20 (it used to be matched in io time: the frame of tick 400)."""
    import can

    from emulator.protocol import Protocol

    fault = '[{t=0.02, kind="frame_drop", message="PLANT_Vehicle", duration_s=0.0}]'
    _ecu1(tmp_path, "duration_s=0.04", f"faults={fault}")
    vehicle_id = Protocol.load().frame_id("PLANT_Vehicle")
    stamps = [
        round(msg.timestamp - 1.7e9, 6)
        for msg in can.LogReader(tmp_path / "can.log")
        if msg.arbitration_id == vehicle_id
    ]
    assert 0.02 not in stamps and 0.019 in stamps and 0.021 in stamps and len(stamps) == 39
