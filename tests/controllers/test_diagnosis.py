"""Open-switch detection in closed loop: the real FOC laws on a small averaged-inverter PMSM with open switches.

The harness (not the bench's plant, which the bench campaign in scripts/measure_detection.py uses): an
isotropic PMSM at a prescribed electrical speed, integrated in 25 us substeps in phase quantities, fed by
three averaged legs (leg voltage = duty x vdc); an open upper switch puts its leg on the lower diode while
the phase current is positive and holds the current at zero instead of letting it turn positive (the
floating phase), an open lower switch the same for negative current. The ECU side is the bench's: the
FOC computes the duties at sample k from the sample of k, the inverter applies them from sample k+1 on.
"""

import math
from pathlib import Path

import numpy as np
import pytest

from controllers.current_loops.plant_model import MotorNominal
from controllers.diagnosis import (
    DetectorConfig,
    FaultCode,
    OpenSwitchDetector,
    code_of_open_switches,
    switch_code,
)
from controllers.foc import FocConfig, FocCurrentControl

NOMINAL = MotorNominal(r_ohm=0.958, ld_h=3.95e-4, lq_h=3.95e-4, psi_f_wb=0.125, pole_pairs=4)
VDC = 150.0
SUBSTEP_S = 25e-6


class Harness:
    def __init__(
        self,
        ts_s,
        law="pi",
        r_scale=1.0,
        l_scale=1.0,
        psi_scale=1.0,
        noise_a=0.1,
        seed=0,
        theta0=0.3,
        omega_e=0.0,
        open_switches=(),
        fault_s=0.0,
        dead_time_v=0.0,
        config=None,
    ):
        self.ts = ts_s
        self.r = NOMINAL.r_ohm * r_scale
        self.l = NOMINAL.ld_h * l_scale
        self.psi = NOMINAL.psi_f_wb * psi_scale
        self.i = [0.0, 0.0, 0.0]
        self.theta = theta0
        self.omega_e = omega_e
        self.open = set(open_switches)
        self.fault_s = fault_s
        self.rng = np.random.default_rng(seed)
        self.noise = noise_a
        self.foc = FocCurrentControl(
            FocConfig(kind=law, motor=NOMINAL, tick_s=ts_s, vdc_v=VDC, stsmc_discretisation="implicit")
        )
        self.dead_time_v = dead_time_v  # leg-voltage loss against the current's sign (dead time), V
        self.detector = OpenSwitchDetector(NOMINAL, ts_s, config)
        self.applied = (0.5, 0.5, 0.5)
        self.t = 0.0
        self.first_code_s = None

    def _advance(self, duties):
        n = max(1, int(round(self.ts / SUBSTEP_S)))
        h = self.ts / n
        faulty = self.t >= self.fault_s
        for _ in range(n):
            legs = []
            for x in range(3):
                v = duties[x] * VDC - math.copysign(self.dead_time_v, self.i[x]) * (self.i[x] != 0.0)
                if faulty and 2 * x in self.open and self.i[x] > 0.0:
                    v = 0.0
                if faulty and 2 * x + 1 in self.open and self.i[x] < 0.0:
                    v = VDC
                legs.append(v)
            mean = sum(legs) / 3.0
            for x in range(3):
                emf = -self.omega_e * self.psi * math.sin(self.theta - 2.0 * math.pi * x / 3.0)
                self.i[x] += h * (legs[x] - mean - self.r * self.i[x] - emf) / self.l
            if faulty:
                for x in range(3):
                    blocked = (2 * x in self.open and self.i[x] > 0.0) or (
                        2 * x + 1 in self.open and self.i[x] < 0.0
                    )
                    if blocked:  # the phase floats: its current stays at zero, the other two carry +-
                        shift = self.i[x] / 2.0
                        self.i[x] = 0.0
                        for y in range(3):
                            if y != x:
                                self.i[y] += shift
            self.theta = (self.theta + self.omega_e * h) % (2.0 * math.pi)

    def run(self, duration_s, iq_ref_of=lambda t: 15.0, gates_on=lambda t: True, handover_s=None):
        """``handover_s``: as the ECU, hand the load over this long after the first report (q demand 0),
        then run the detector's leg test and switch the gates off when it is over."""
        for _ in range(int(round(duration_s / self.ts))):
            sampled = [c + self.noise * self.rng.standard_normal() for c in self.i]
            on = gates_on(self.t)
            iq_ref, id_ref = iq_ref_of(self.t), 0.0
            if handover_s is not None and self.first_code_s is not None:
                if self.t >= self.first_code_s + handover_s:
                    iq_ref = 0.0
                    on = on and self.detector.leg_test_pending
                    if self.detector.start_leg_test():
                        self.foc.reset()
                id_ref = self.detector.id_reference_a(self.theta)
            if on:
                out = self.foc.step(*sampled, self.theta, self.omega_e, iq_ref, id_ref)
                duties = (out.duty_a, out.duty_b, out.duty_c)
            else:
                self.foc.reset()
                duties = (0.5, 0.5, 0.5)
            code = self.detector.step(*sampled, self.theta, self.omega_e, VDC, duties, on)
            if code != FaultCode.NONE and self.first_code_s is None:
                self.first_code_s = self.t
            self._advance(self.applied if on else (0.5, 0.5, 0.5))
            self.applied = duties
            self.t += self.ts
        return self.detector.code


def standstill_angle(phase, upper):
    """A rotor angle at which a positive iq puts 0.94 of the vector into ``phase`` with the blocked sign."""
    axis = phase * 2.0 * math.pi / 3.0
    return (axis - math.pi / 2.0 + (0.35 if upper else math.pi + 0.35)) % (2.0 * math.pi)


RATES = [1e-3, 5e-5]
LEG_TEST = DetectorConfig(test_current_a=10.0)  # the leg test is off unless configured


@pytest.mark.parametrize("ts_s", RATES, ids=["1kHz", "20kHz"])
@pytest.mark.parametrize("switch", range(6), ids=[f"S{s + 1}" for s in range(6)])
def test_each_switch_at_standstill_named_within_10_ms(ts_s, switch):
    phase, upper = switch // 2, switch % 2 == 0
    h = Harness(
        ts_s,
        theta0=standstill_angle(phase, upper),
        open_switches=(switch,),
        fault_s=0.05,
        r_scale=1.03,
        l_scale=0.97,
        psi_scale=1.02,
        seed=switch,
    )
    assert h.run(0.1) == switch_code(phase, upper)
    assert 0.05 <= h.first_code_s <= 0.06, h.first_code_s


@pytest.mark.parametrize("ts_s", RATES, ids=["1kHz", "20kHz"])
@pytest.mark.parametrize("switch", range(6), ids=[f"S{s + 1}" for s in range(6)])
def test_each_switch_while_turning_named_within_20_ms(ts_s, switch):
    h = Harness(
        ts_s,
        omega_e=300.0,
        open_switches=(switch,),
        fault_s=0.05,
        r_scale=0.97,
        l_scale=1.03,
        psi_scale=0.97,
        seed=10 + switch,
    )
    assert h.run(0.1) == switch_code(switch // 2, switch % 2 == 0)
    assert 0.05 <= h.first_code_s <= 0.07, h.first_code_s


@pytest.mark.parametrize("ts_s", RATES, ids=["1kHz", "20kHz"])
@pytest.mark.parametrize("phase", range(3), ids="abc")
def test_open_leg_while_turning_is_an_open_phase(ts_s, phase):
    h = Harness(ts_s, omega_e=300.0, open_switches=(2 * phase, 2 * phase + 1), fault_s=0.05, seed=phase)
    assert h.run(0.12) == FaultCode(FaultCode.OPEN_PHASE_A + phase)
    assert 0.05 <= h.first_code_s <= 0.07
    assert h.detector.latched_time_s == pytest.approx(h.first_code_s, abs=h.ts)


@pytest.mark.parametrize("ts_s", RATES, ids=["1kHz", "20kHz"])
@pytest.mark.parametrize("law", ["pi", "sade-stsmc"])
@pytest.mark.parametrize("switch", range(6), ids=[f"S{s + 1}" for s in range(6)])
def test_leg_test_after_the_handover_tells_an_open_leg_from_one_switch(ts_s, law, switch):
    """At a standstill the law asks the phase for one sign only: the first report is a switch; the d-axis
    leg test after the handover names the open phase, and leaves a single open switch as it is."""
    phase, upper = switch // 2, switch % 2 == 0
    theta0 = standstill_angle(phase, upper)
    for leg in (False, True):
        opened = (2 * phase, 2 * phase + 1) if leg else (switch,)
        h = Harness(
            ts_s, law=law, theta0=theta0, open_switches=opened, fault_s=0.05, seed=switch, config=LEG_TEST
        )
        code = h.run(0.12, handover_s=0.012)
        assert h.detector.latched_time_s == pytest.approx(h.first_code_s, abs=h.ts)
        assert 0.05 <= h.first_code_s <= 0.06, h.first_code_s
        if leg:
            assert code == FaultCode(FaultCode.OPEN_PHASE_A + phase), (leg, code)
            assert h.detector.code_tick * h.ts <= h.first_code_s + 0.012 + 0.02
        else:
            assert code == switch_code(phase, upper), (leg, code)
        assert not h.detector.leg_test_pending  # over: the gates may go off


def test_no_leg_test_without_a_report_or_when_configured_off():
    h = Harness(1e-3, theta0=0.3, config=LEG_TEST)
    h.run(0.05, handover_s=0.0)
    assert not h.detector.leg_test_pending and h.detector.id_reference_a(0.3) == 0.0
    h = Harness(
        1e-3,
        theta0=standstill_angle(1, True),
        open_switches=(2, 3),
        fault_s=0.02,
        config=DetectorConfig(),
    )
    assert h.run(0.1, handover_s=0.012) == FaultCode.OPEN_S3
    assert not h.detector.start_leg_test()


def test_switches_of_two_phases_are_open_multiple():
    h = Harness(1e-3, omega_e=300.0, open_switches=(0, 3), fault_s=0.05)
    assert h.run(0.15) == FaultCode.OPEN_MULTIPLE


@pytest.mark.parametrize("law", ["sade-stsmc", "stsmc", "hinf"])
def test_high_gain_law_does_not_hide_the_open_switch(law):
    # S3 open at standstill with phase b asked for 0.64 of the q current (theta_e = 340 deg): the law
    # pushes id to make what torque it can without phase b; its voltage command still asks for
    # positive phase-b current, which the model residual sees
    h = Harness(
        1e-3,
        law=law,
        theta0=math.radians(340.0),
        open_switches=(2,),
        fault_s=0.05,
        r_scale=1.03,
        psi_scale=0.97,
    )
    assert h.run(0.15) == FaultCode.OPEN_S3
    assert h.first_code_s <= 0.05 + 0.02


def _busy_reference(seed, duration_s):
    """Load steps and ramps between -27 A and 27 A, a new segment every 10-150 ms."""
    rng = np.random.default_rng(seed)
    segments, t = [], 0.0
    while t < duration_s:
        length = float(rng.uniform(0.01, 0.15))
        segments.append((t, length, bool(rng.integers(0, 2)), *rng.uniform(-27.0, 27.0, 2)))
        t += length

    def ref(time_s):
        for t0, length, ramp, start, end in segments:
            if time_s < t0 + length:
                return start + (end - start) * (time_s - t0) / length if ramp else start
        return 0.0

    return ref


@pytest.mark.parametrize("law", ["pi", "sade-stsmc"])
@pytest.mark.parametrize("omega_e", [0.0, 40.0, 300.0, -600.0, -1000.0])
@pytest.mark.parametrize(
    "scales",
    [(1.03, 0.97, 1.03), (0.97, 1.03, 0.97), (0.75, 0.75, 1.0)],
    ids=["spread+", "spread-", "mismatch0.75"],
)
def test_no_false_alarm_on_load_steps_spread_and_mismatch(law, omega_e, scales):
    r_scale, l_scale, psi_scale = scales
    h = Harness(
        1e-3,
        law=law,
        omega_e=omega_e,
        r_scale=r_scale,
        l_scale=l_scale,
        psi_scale=psi_scale,
        seed=int(abs(omega_e)) + 7,
        theta0=1.1,
    )
    assert h.run(1.5, iq_ref_of=_busy_reference(int(abs(omega_e)), 1.5)) == FaultCode.NONE


@pytest.mark.parametrize("omega_e", [300.0, -1000.0])
def test_no_false_alarm_at_20_khz_on_load_steps(omega_e):
    # -1000 rad/s: the back-EMF is above what the DC link opposes, the law saturates and the residual is
    # large, the region where the clamped form of the blocked-phase test looks
    h = Harness(5e-5, omega_e=omega_e, r_scale=0.75, l_scale=0.75, seed=3)
    assert h.run(0.4, iq_ref_of=_busy_reference(5, 0.4)) == FaultCode.NONE


def test_gates_off_and_on_again_is_no_fault():
    h = Harness(1e-3, omega_e=100.0)
    code = h.run(0.4, gates_on=lambda t: not 0.1 <= t < 0.15 and not 0.2 <= t < 0.201)
    assert code == FaultCode.NONE


def test_no_verdict_while_nothing_asks_for_current():
    # an open switch that no current needs is latent: the law commands no current, nothing is blocked
    h = Harness(1e-3, theta0=standstill_angle(0, True), open_switches=(0,), fault_s=0.02)
    assert h.run(0.2, iq_ref_of=lambda t: 0.0) == FaultCode.NONE


def test_code_names_the_set_of_open_switches():
    assert code_of_open_switches(set()) == FaultCode.NONE
    assert code_of_open_switches({2}) == FaultCode.OPEN_S3
    assert code_of_open_switches({4, 5}) == FaultCode.OPEN_PHASE_C
    assert code_of_open_switches({0, 3}) == FaultCode.OPEN_MULTIPLE
    assert int(FaultCode.OPEN_MULTIPLE) == 10


def test_thresholds_are_physical_and_validated():
    with pytest.raises(ValueError):
        DetectorConfig(confirm_s=0.0)
    with pytest.raises(ValueError):
        OpenSwitchDetector(NOMINAL, 0.0)
    with pytest.raises(ValueError):
        OpenSwitchDetector(NOMINAL, 1e-3).step(float("nan"), 0.0, 0.0, 0.0, 0.0, VDC, (0.5, 0.5, 0.5), True)


def test_dead_time_zone_is_no_open_phase_when_the_ecu_states_its_dead_time():
    # 1 us dead time at 20 kHz on 150 V: 3 V per leg against the current, 4 V phase error at most; at
    # small currents the inverter cannot push current through it, which looks like floating phases
    dead_v = VDC * 1e-6 * 20e3
    ref = _busy_reference(11, 1.0)

    def small(t):
        return 0.15 * ref(t)  # +-4 A

    blind = Harness(1e-3, omega_e=300.0, dead_time_v=dead_v, seed=4)
    aware = Harness(
        1e-3,
        omega_e=300.0,
        dead_time_v=dead_v,
        seed=4,
        config=DetectorConfig(inverter_voltage_error_v=4.0 / 3.0 * dead_v),
    )
    assert blind.run(1.0, iq_ref_of=small) != FaultCode.NONE  # the margin is needed ...
    assert aware.run(1.0, iq_ref_of=small) == FaultCode.NONE  # ... and enough


def test_dead_time_aware_detector_still_names_the_switch():
    dead_v = VDC * 1e-6 * 20e3
    h = Harness(
        1e-3,
        omega_e=300.0,
        dead_time_v=dead_v,
        open_switches=(3,),
        fault_s=0.05,
        config=DetectorConfig(inverter_voltage_error_v=4.0 / 3.0 * dead_v),
    )
    assert h.run(0.1) == FaultCode.OPEN_S4
    assert h.first_code_s <= 0.07


@pytest.mark.parametrize("switch", [0, 5], ids=["S1", "S6"])
def test_phase_clamped_on_the_partner_diode_is_blocked_too(switch):
    # at -1000 rad/s the back-EMF (125 V peak) exceeds what 150 V of DC link can oppose (87 V): the
    # faulted phase conducts through the open switch's partner diode instead of floating, with its leg
    # on the other rail. It carries current, but much less than the commanded leg voltage makes in the
    # model: the clamped form of the blocked-phase test names the switch within 5 ms; the floating form
    # alone waited for the average over a revolution (9-10 ms)
    spread = {"r_scale": 1.03, "l_scale": 0.97, "psi_scale": 0.97}
    h = Harness(1e-3, omega_e=-1000.0, theta0=1.0, open_switches=(switch,), fault_s=0.05, seed=1, **spread)
    assert h.run(0.1, iq_ref_of=lambda t: 20.0) == switch_code(switch // 2, switch % 2 == 0)
    assert h.detector.detected_by == "model-residual"
    assert h.first_code_s <= 0.05 + 5e-3, h.first_code_s


@pytest.mark.slow
@pytest.mark.parametrize("law", ["pi", "hinf"])
def test_open_switch_found_while_the_load_step_back_drives_a_holding_drive(law):
    """The bench's hold condition (e1 with the seed-2 spread and noise, 20 kHz current loop): S1 opens at
    0.4 s while phase a carries no current (latent); the 20 N m step at 0.5 s back-drives the rotor, the
    law asks phase a for positive current from 0.502 s, and its lower diode carries part of it. The
    clamped form names S1 within 10 ms of that; the floating form alone waited until the position loop
    turned the rotor back across a floating interval (0.557 s)."""
    from emulator import scenario
    from emulator.campaign.seeding import seed_overrides
    from emulator.runner.offline import OfflineBench

    path = Path(__file__).resolve().parents[2] / "scenarios/paper/e1_angle_step.toml"
    over = [
        'isolation="detected"',
        "ecu.detector=true",
        "ecu.current_loop_hz=20000",
        f'controller="{law}"',
        "duration_s=0.515",
        "faults=[{t=0.4,kind='gate_open',motor=1,switches=['S1']}]",
    ]
    scen = scenario.load(path, over + seed_overrides(2, scenario.load(path, over).data))
    bench = OfflineBench(scen, None)
    bench.run()
    ecu1, ecu2 = bench.nodes["ecu1"], bench.nodes["ecu2"]
    assert ecu1.fault_code == FaultCode.OPEN_S1 and ecu2.fault_code == FaultCode.NONE
    assert 0.502 <= ecu1.fault_tick * scen.tick_s <= 0.512, ecu1.fault_tick
