"""Open-switch detection on synthetic sampled currents: right switch within a stated number of ticks,
no false alarm over long healthy runs with noise, load steps, fast reference changes and speed reversals."""

import math

import numpy as np
import pytest

from controllers.diagnosis import DetectorConfig, FaultCode, OpenSwitchDetector, switch_code

TS = 1e-3


def inverse_park(i_d, i_q, theta):
    alpha = i_d * math.cos(theta) - i_q * math.sin(theta)
    beta = i_d * math.sin(theta) + i_q * math.cos(theta)
    return (alpha, -0.5 * alpha + math.sqrt(3) / 2 * beta, -0.5 * alpha - math.sqrt(3) / 2 * beta)


def open_switch(currents, phase, upper):
    """Remove the half-wave the open switch cannot carry (the phase sits at zero), and let the other two
    phases carry the rest (they still sum to zero)."""
    i = list(currents)
    clamped = min(i[phase], 0.0) if upper else max(i[phase], 0.0)
    missing = i[phase] - clamped
    i[phase] = clamped
    for other in range(3):
        if other != phase:
            i[other] += 0.5 * missing
    return i


def run(
    detector,
    ticks,
    iq_ref_of,
    omega_e_of,
    fault=None,
    fault_tick=0,
    noise_a=0.0,
    seed=0,
    theta0=0.3,
    offset_a=(0.0, 0.0, 0.0),
    gain=(1.0, 1.0, 1.0),
):
    """Drive the detector for ``ticks``: the dq current follows the reference of the previous tick as an
    underdamped second-order loop (40 Hz, damping 0.6: not the detector's first-order model), with a d-axis
    transient when iq moves; returns the tick of the first non-NONE code (or None) and the final code."""
    rng = np.random.default_rng(seed)
    wn, zeta = 2 * math.pi * 40.0, 0.6
    i_d = i_q = di_q = 0.0
    ref_prev = 0.0
    theta = theta0
    first = None
    for k in range(ticks):
        iq_ref = iq_ref_of(k)
        i_q_old = i_q
        for _ in range(10):  # semi-implicit Euler, 0.1 ms substeps
            di_q += (wn * wn * (ref_prev - i_q) - 2 * zeta * wn * di_q) * TS / 10
            i_q += di_q * TS / 10
        i_d = 0.8 * i_d - 0.05 * (i_q - i_q_old)  # cross-coupling transient in d
        ref_prev = iq_ref
        currents = inverse_park(i_d, i_q, theta)
        if fault is not None and k >= fault_tick:
            currents = open_switch(currents, *fault)
        sampled = [gain[p] * currents[p] + offset_a[p] + noise_a * rng.standard_normal() for p in range(3)]
        code = detector.step(*sampled, theta % (2 * math.pi), 0.0, iq_ref)
        if code != FaultCode.NONE and first is None:
            first = k
        theta += omega_e_of(k) * TS
    return first, detector.code


@pytest.mark.parametrize("phase", [0, 1, 2])
@pytest.mark.parametrize("upper", [True, False])
def test_clamped_phase_at_standstill_detected_within_6_ticks(phase, upper):
    # hold position: DC currents; choose the rotor angle so the faulted phase carries the current with the
    # sign the open switch blocks (expected phase current = 20 A * cos(angle - phase axis) >= 10 A)
    axis = phase * 2 * math.pi / 3
    theta = axis - math.pi / 2 + (0.2 if upper else math.pi + 0.2)  # q axis near +/- the phase axis
    det = OpenSwitchDetector()
    first, code = run(
        det,
        400,
        lambda k: 20.0,
        lambda k: 0.0,
        fault=(phase, upper),
        fault_tick=200,
        noise_a=0.1,
        theta0=theta,
    )
    assert code == switch_code(phase, upper)
    assert 200 <= first <= 206, first
    assert det.latched_tick == first and det.detected_by == "stuck-phase"


@pytest.mark.parametrize("f_e_hz,max_ticks", [(10.0, 60), (50.0, 30), (200.0, 45), (400.0, 45)])
@pytest.mark.parametrize("upper", [True, False])
def test_half_wave_at_speed_detected_with_right_switch(f_e_hz, max_ticks, upper):
    det = OpenSwitchDetector()
    first, code = run(
        det,
        600,
        lambda k: 15.0,
        lambda k: 2 * math.pi * f_e_hz,
        fault=(0, upper),
        fault_tick=300,
        noise_a=0.1,
    )
    assert code == switch_code(0, upper)
    assert 300 <= first <= 300 + max_ticks, (first, det.detected_by)


def test_open_phase_upgrades_after_both_signs_seen():
    det = OpenSwitchDetector()

    def phase_open(c):
        return [0.0, c[1] + 0.5 * c[0], c[2] + 0.5 * c[0]]  # both switches of phase a open

    theta = 0.0
    for k in range(300):
        currents = inverse_park(0.0, 15.0, theta)
        if k >= 100:
            currents = phase_open(currents)
        det.step(*currents, theta % (2 * math.pi), 0.0, 15.0)
        theta += 2 * math.pi * 20.0 * TS
    assert det.code == FaultCode.OPEN_PHASE_A
    assert 100 <= det.latched_tick <= 130


def _busy_reference(seed):
    """Load steps, fast reversals and ramps between -30 and 30 A, new segment every 10-150 ms."""
    rng = np.random.default_rng(seed)
    segments = []
    k = 0
    while k < 200_000:
        length = int(rng.integers(10, 150))
        kind = rng.integers(0, 3)
        start, end = rng.uniform(-30, 30, 2)
        segments.append((k, length, kind, start, end))
        k += length

    table = []
    for _s0, length, kind, start, end in segments:
        for j in range(length):
            table.append(start + (end - start) * j / length if kind == 2 else start)  # ramp or step
    return lambda tick: table[tick]


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_no_false_alarm_over_long_healthy_runs(seed):
    # 60 s at 1 kHz per seed: standstill, slow and fast rotation, reversals (electrical speed profile)
    ref = _busy_reference(seed)

    def speed(k):
        return 2 * math.pi * 150.0 * math.sin(2 * math.pi * k * TS / 7.0) ** 3

    det = OpenSwitchDetector()
    first, code = run(
        det, 60_000, ref, speed, noise_a=0.2, seed=seed, offset_a=(0.05, -0.03, 0.0), gain=(1.01, 0.99, 1.0)
    )
    assert first is None and code == FaultCode.NONE


def test_no_false_alarm_short_healthy_run_at_standstill_and_speed():
    ref = _busy_reference(3)
    for omega in (lambda k: 0.0, lambda k: 2 * math.pi * 60.0):
        det = OpenSwitchDetector()
        first, _ = run(det, 8_000, ref, omega, noise_a=0.2, seed=3)
        assert first is None


def test_no_verdict_without_current():
    det = OpenSwitchDetector()
    first, code = run(det, 500, lambda k: 0.5, lambda k: 0.0, fault=(0, True), fault_tick=100, theta0=1.6)
    assert first is None and code == FaultCode.NONE


def test_config_validation():
    with pytest.raises(ValueError):
        DetectorConfig(confirm_ticks=0)
    with pytest.raises(ValueError):
        OpenSwitchDetector().step(float("nan"), 0.0, 0.0, 0.0, 0.0, 1.0)


def test_balanced_currents_raise_no_fault():
    """(Its cost per call, budget 20 us, is measured by scripts/bench_controllers.py.)"""
    det = OpenSwitchDetector()
    samples = [
        (
            10 * math.cos(0.1 * k),
            10 * math.cos(0.1 * k - 2.0944),
            10 * math.cos(0.1 * k + 2.0944),
            (0.1 * k) % (2 * math.pi),
        )
        for k in range(2000)
    ]
    for ia, ib, ic, th in samples:
        det.step(ia, ib, ic, th, 0.0, 10.0)
    assert det.code == FaultCode.NONE
