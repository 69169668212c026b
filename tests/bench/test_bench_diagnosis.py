"""The ECU's open-switch detector in the bench (offline: the same nodes, frames and tick order as lockstep).

The case that hid the fault from the earlier reference-based detector: e4 (S3 of motor 1 open at 0.2 s
near the end of the step) under SADE-STSMC, where the angle loop parks the rotor at theta_e of about
300 deg and the current the motor can still make lies near the q axis. Seeds as in the paper runs
(0.1 A noise, +-3 % parameter spread the ECU is not told about).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from emulator import scenario
from emulator.campaign.seeding import seed_overrides
from emulator.runner.offline import OfflineBench

REPO = Path(__file__).resolve().parents[2]
E4 = REPO / "scenarios" / "paper" / "e4_fault_late.toml"


def run_offline(path: Path, overrides: list[str], seed: int) -> OfflineBench:
    base = scenario.load(path, overrides)
    bench = OfflineBench(scenario.load(path, overrides + seed_overrides(seed, base.data)), None)
    bench.run()
    return bench


@pytest.mark.parametrize("law", ["sade-stsmc", "stsmc"])
def test_high_gain_law_in_e4_cannot_hide_the_open_switch(law):
    bench = run_offline(E4, ['isolation="detected"', f'controller="{law}"', "duration_s=0.3"], seed=2)
    ecu1, ecu2 = bench.nodes["ecu1"], bench.nodes["ecu2"]
    assert ecu1.fault_code == 3  # open_S3, the switch that was opened
    assert 0 < ecu1.fault_tick - 200 <= 40  # latent until phase b needs positive current (~15 ms here)
    assert ecu1.detector.detected_by == "model-residual"
    assert ecu2.fault_code == 0 and ecu2.fault_tick is None


def test_open_leg_while_turning_is_named_as_the_phase():
    faults = "faults=[{t=0.03,kind='gate_open',motor=1,switches=['S5','S6']}]"
    path = REPO / "scenarios" / "paper" / "e1_angle_step.toml"
    bench = run_offline(path, ['isolation="detected"', 'controller="pi"', "duration_s=0.2", faults], seed=3)
    assert bench.nodes["ecu1"].fault_code == 9  # open_phase_c
    assert bench.nodes["ecu2"].fault_code == 0
