"""Mean-deviation coupling: paper's stability numbers, gain bounds, loop margin, behaviour in a two-motor loop."""

import math

import numpy as np
import pytest

from controllers.coupling import (
    CouplingConfig,
    MeanDeviationCoupling,
    difference_loop_gain_margin,
    gain_bounds,
    stability_numbers,
)
from controllers.fuzzy import OUTPUT_RANGES

R_OHM, LQ_H = 0.958, 3.95e-4


def test_stability_numbers_of_section_4_2_4():
    s = stability_numbers()
    assert s.margin == pytest.approx(1.008, abs=1e-12)
    assert s.lambda_f == pytest.approx(20.16, abs=1e-9)
    assert s.alpha_f == pytest.approx(0.1, abs=1e-12)
    assert s.alpha_candidates[1] == pytest.approx(0.1, abs=1e-12)
    # 2 * 1.008 / 3.95e-4 = 5103.80; the paper prints 5101.27 (= 2 * 1.0075 / 3.95e-4, a rounding slip)
    assert s.alpha_candidates[0] == pytest.approx(5103.797, abs=1e-3)
    assert s.alpha_candidates[0] == pytest.approx(5101.27, rel=1e-3)
    assert s.stable
    assert not stability_numbers(r_ohm=0.0, kp_min=0.01, rho_d=0.1).stable


def test_gain_bounds_eq_46_47():
    b = gain_bounds(points=61)
    for k, (lo, hi) in enumerate(OUTPUT_RANGES):
        assert 0.0 < lo <= b.minimum[k] < b.maximum[k] <= hi
        # bounded rates: a finite Lipschitz constant, no larger than the whole range per half set spacing
        assert 0.0 < b.slope_e[k] <= 2.0 * (hi - lo) and 0.0 < b.slope_de[k] <= 2.0 * (hi - lo)
    # centroids of the end sets: Kp never reaches the domain ends
    assert b.minimum[0] == pytest.approx(0.338, abs=2e-3) and b.maximum[0] == pytest.approx(4.762, abs=2e-3)


@pytest.mark.parametrize("ts", [5e-5, 1e-4, 1e-3, 2e-3])
def test_difference_loop_gain_margin(ts):
    fuzzy = difference_loop_gain_margin(CouplingConfig(kind="fuzzy-pid", tick_s=ts))
    pid = difference_loop_gain_margin(CouplingConfig(kind="pid", tick_s=ts))
    assert fuzzy >= 1.8, fuzzy  # measured 1.90 .. 2.19
    assert pid >= 3.5, pid  # measured 3.93 .. 4.54
    # the gains taken literally (Kp in A/A, Ki in 1/s, Kd in s) are unstable in the sampled loop
    wc = CouplingConfig(tick_s=ts).bandwidth_rad_s
    literal = CouplingConfig(kind="fuzzy-pid", tick_s=ts, kp_scale=1.0, ki_scale=1.0 / wc, kd_scale=wc)
    assert difference_loop_gain_margin(literal) == 0.0


def _two_motor_loop(
    kind, ts=1e-3, duration_s=0.6, dc_gain=(1.0, 1.0), noise_a=0.0, seed=0, mismatch=0.75, voltage_step_v=2.0
):
    """Two first-order current plants (motor 1 with R, L x mismatch), each under a PI designed for the
    common bandwidth fs/20 with a one-tick computation delay; each coupling sees the peer's current one
    tick late; ``dc_gain`` scales each loop's reference (a loop that does not track exactly)."""
    rng = np.random.default_rng(seed)
    wc = 2 * math.pi / (20 * ts)
    rs, ls = (R_OHM * mismatch, R_OHM), (LQ_H * mismatch, LQ_H)
    a = [math.exp(-r_ohm / l_h * ts) for r_ohm, l_h in zip(rs, ls)]
    cfg = CouplingConfig(kind=kind, tick_s=ts)
    couplings = [MeanDeviationCoupling(cfg), MeanDeviationCoupling(cfg)]
    i = [0.0, 0.0]
    integ = [0.0, 0.0]
    v_pending = [0.0, 0.0]
    last_meas = [0.0, 0.0]
    d_hist, u_hist = [], []
    for k in range(int(round(duration_s / ts))):
        t = k * ts
        demand = 0.0 if t < 0.01 else (10.0 if t < 0.3 else 20.0)
        meas = [i[j] + noise_a * rng.standard_normal() for j in range(2)]
        v = [0.0, 0.0]
        u = [0.0, 0.0]
        for j in range(2):
            u[j] = couplings[j].step(meas[j], last_meas[1 - j], True)
            err = dc_gain[j] * (demand + u[j]) - meas[j]
            integ[j] += R_OHM * wc * ts * err
            v[j] = LQ_H * wc * err + integ[j]
        for j in range(2):
            disturbance = voltage_step_v if (j == 0 and t >= 0.15) else 0.0
            i[j] = a[j] * i[j] + (1 - a[j]) * (v_pending[j] - disturbance) / rs[j]
            v_pending[j] = v[j]
        last_meas = meas
        d_hist.append(i[0] - i[1])
        u_hist.append(u)
    return np.array(d_hist), np.array(u_hist)


@pytest.mark.parametrize("ts", [1e-3, 1e-4])
@pytest.mark.parametrize("kind", ["none", "pid", "fuzzy-pid"])
def test_two_motor_loop_stays_stable_with_noise(kind, ts):
    d, u = _two_motor_loop(kind, ts=ts, noise_a=0.2)
    n_tail = int(round(0.05 / ts))
    assert np.all(np.isfinite(d))
    assert np.abs(d).max() < 4.0  # peaks of the uncoupled loop are about 2.5-2.8 A
    assert np.sqrt(np.mean(d[-n_tail:] ** 2)) < 0.3  # noise-level mismatch at the end, no limit cycle
    assert np.abs(u).max() <= 5.0 + 1e-12


@pytest.mark.parametrize("kind", ["pid", "fuzzy-pid"])
def test_coupling_removes_a_static_mismatch(kind):
    # loop 2 delivers only 90 % of its reference: without coupling iq2 stays 2 A below iq1 at 20 A
    d_none, _ = _two_motor_loop("none", dc_gain=(1.0, 0.9), duration_s=1.2, voltage_step_v=0.0)
    d, u = _two_motor_loop(kind, dc_gain=(1.0, 0.9), duration_s=1.2, voltage_step_v=0.0)
    assert d_none[-1] == pytest.approx(2.0, abs=0.02)
    assert abs(d[-1]) < 0.05, d[-1]
    assert u[-1][0] < 0.0 < u[-1][1]  # motor 1 lowered, motor 2 raised


def test_pid_compensations_are_opposite_and_zero_when_equal():
    cfg = CouplingConfig(kind="pid")
    c1, c2 = MeanDeviationCoupling(cfg), MeanDeviationCoupling(cfg)
    for k in range(50):
        i1, i2 = 10.0 + 0.5 * math.sin(0.2 * k), 9.0
        assert c1.step(i1, i2, True) == pytest.approx(-c2.step(i2, i1, True), abs=1e-12)
    fresh = MeanDeviationCoupling(cfg)
    assert all(fresh.step(7.0, 7.0, True) == 0.0 for _ in range(10))
    assert MeanDeviationCoupling(CouplingConfig(kind="none")).step(0.0, 10.0, True) == 0.0


def test_disable_decays_without_a_step_and_reset_clears():
    cfg = CouplingConfig(kind="fuzzy-pid", tick_s=1e-3)
    c = MeanDeviationCoupling(cfg)
    for _ in range(300):
        u = c.step(8.0, 10.0, True)
    assert u > 0.5
    first = c.step(8.0, 10.0, False)
    assert first == pytest.approx(u * math.exp(-1e-3 / cfg.release_time_s), rel=1e-12)
    for _ in range(9):
        last = c.step(8.0, 10.0, False)
    assert abs(last) < 0.01 * u  # 10 ms = 5 release time constants
    # re-enabling starts without a derivative kick: the first output is the P term + decayed integral
    c.step(8.0, 10.0, True)
    c.reset()
    assert c.output_a == 0.0 and c.step(10.0, 10.0, True) == 0.0


def test_anti_windup_and_clamp():
    cfg = CouplingConfig(kind="fuzzy-pid", tick_s=1e-3, output_limit_a=1.0, integral_limit_a=0.8)
    c = MeanDeviationCoupling(cfg)
    for _ in range(3000):  # 3 s of a large deviation
        u = c.step(0.0, 20.0, True)
    assert u == pytest.approx(1.0)
    assert abs(c._integral_a) <= 0.8 + 1e-12
    # the deviation reverses: the output must leave the clamp at once, not after unwinding
    outputs = [c.step(20.0, 0.0, True) for _ in range(5)]
    assert outputs[0] < 1.0 and outputs[-1] < 0.0


def test_config_validation():
    with pytest.raises(ValueError):
        CouplingConfig(kind="fuzzy")
    with pytest.raises(ValueError):
        CouplingConfig(tick_s=5e-3)
    with pytest.raises(ValueError):
        MeanDeviationCoupling(CouplingConfig()).step(float("nan"), 0.0, True)
