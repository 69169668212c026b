"""The ECU's leg test on the offline bench: an open leg at a standstill (the law asks the phase for one sign
only) is first reported as that switch; with `[ecu] leg_test_current_a` the faulty drive runs the
detector's d-axis test after the handover and names the open phase, then switches its gates off."""

from __future__ import annotations

import pytest

from emulator import scenario
from emulator.campaign.seeding import seed_overrides
from emulator.nodes.ecu import EcuState
from emulator.runner.offline import OfflineBench
from tests.bench.conftest import REPO

E1 = REPO / "scenarios" / "paper" / "e1_angle_step.toml"
OPEN_LEG_C_AT_HOLD = [
    'isolation="detected"',
    'controller="pi"',
    "duration_s=0.48",
    "faults=[{t=0.4,kind='gate_open',motor=1,switches=['S5','S6']}]",
]


def run_ecu1(*sets: str):
    overrides = OPEN_LEG_C_AT_HOLD + list(sets)
    base = scenario.load(E1, overrides)
    bench = OfflineBench(scenario.load(E1, overrides + seed_overrides(1, base.data)), None)
    bench.run()
    return bench.nodes["ecu1"], bench.nodes["ecu2"]


@pytest.mark.slow
def test_open_leg_at_hold_is_an_open_phase_only_with_the_leg_test():
    ecu1, ecu2 = run_ecu1()
    assert ecu1.fault_code == 6  # open_S6: the one sign the law asked for
    tested, ecu2_tested = run_ecu1("ecu.leg_test_current_a=10.0")
    assert tested.fault_code == 9  # open_phase_c
    assert tested.fault_tick == ecu1.fault_tick  # the first report is the same switch, at the same tick
    # the handover takes about 50 ms here, then the 20 ms test names the phase
    assert tested.detector.code_tick * tested.detector.sample_period_s <= 0.4 + 0.1
    assert not tested.detector.leg_test_pending and tested.state == EcuState.GATES_OFF
    assert ecu2.fault_code == ecu2_tested.fault_code == 0
