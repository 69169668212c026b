"""Supervisor laws on a rigid-body model: 720 deg step with load steps, saturation, demand split."""

import math

import pytest

from controllers.steering import (
    AngleController,
    DemandSplitter,
    Mode,
    ReferenceShaper,
    ReferenceShaperConfig,
    design,
    split_demand,
    steering_to_motor_angle,
)
from emulator.physics.parameters import STEERING_WHEEL_TO_MOTOR_RATIO

# plain numbers of a plausible actuator (not the plant's file): two rotors + gears + rack reflected to the
# motor shaft, Kt = 1.5 p psi_f = 1.5 * 4 * 0.08 for one motor
J_TOTAL, B_VISC, KT, TS = 1.2e-3, 1e-3, 0.48, 1e-3
CURRENT_LIMIT = 120.0  # total of both motors (A)


def _simulate(
    speed_bandwidth_hz=20.0,
    rate_limit=63.0,
    loads=((0.1, 20.0), (0.5, 40.0)),
    duration=1.0,
    use_measured_speed=True,
):
    """Rigid body J dw/dt = Kt I - B w - T_load (10 substeps per tick); the current demand reaches the
    shaft two ticks later (bus + ECU computation delay) through a first-order current loop at fs/20."""
    gains = design(J_TOTAL, KT, TS, speed_bandwidth_hz, CURRENT_LIMIT)
    ctl = AngleController(gains)
    shaper = ReferenceShaper(ReferenceShaperConfig(TS, rate_limit))
    w_current = 2 * math.pi / (20 * TS)
    theta = omega = current = 0.0
    pending = [0.0, 0.0]
    target = steering_to_motor_angle(math.radians(45.0), STEERING_WHEEL_TO_MOTOR_RATIO)
    rows = []
    sub = 10
    dt = TS / sub
    for k in range(int(round(duration / TS))):
        t = k * TS
        ref, ref_rate = shaper.step(target)
        demand = ctl.step(ref, theta, omega if use_measured_speed else None, ref_rate)
        pending.append(demand)
        command = pending.pop(0)
        load = 0.0
        for t_load, value in loads:
            if t >= t_load:
                load = value
        for _ in range(sub):
            current += (command - current) * (1 - math.exp(-w_current * dt))
            omega += (KT * current - B_VISC * omega - load) / J_TOTAL * dt
            theta += omega * dt
        rows.append((t, ref, theta, demand))
    return rows, target


def _window(rows, t0, t1):
    return [r for r in rows if t0 <= r[0] < t1]


def test_ratio():
    assert math.degrees(
        steering_to_motor_angle(math.radians(45.0), STEERING_WHEEL_TO_MOTOR_RATIO)
    ) == pytest.approx(720.0)


@pytest.mark.parametrize("use_measured_speed", [True, False])
def test_720_deg_step_settles_and_rejects_load_steps(use_measured_speed):
    rows, target = _simulate(use_measured_speed=use_measured_speed)
    five_deg = math.radians(5.0)
    # the ramp (0.2 s at 63 rad/s) is tracked while the first load (10 Nm per motor) hits at 0.1 s
    assert max(abs(r[2] - r[1]) for r in _window(rows, 0.0, 0.1)) < math.radians(30.0)
    # settled to 720 +- 5 deg by 0.45 s, before the second load step
    assert all(abs(r[2] - target) < five_deg for r in _window(rows, 0.45, 0.5))
    # the second load step (20 Nm per motor): bounded dip, back within 5 deg by 0.8 s, 0.5 deg at the end
    assert max(abs(r[2] - target) for r in _window(rows, 0.5, 1.0)) < math.radians(180.0)
    assert all(abs(r[2] - target) < five_deg for r in _window(rows, 0.8, 1.0))
    assert abs(rows[-1][2] - target) < math.radians(0.5)
    # the demand holds the 40 Nm load: I = 40 / Kt, within the limit
    assert rows[-1][3] == pytest.approx(40.0 / KT, rel=0.02)
    assert max(abs(r[3]) for r in rows) <= CURRENT_LIMIT


def test_raw_step_saturates_without_windup():
    rows, target = _simulate(rate_limit=None, loads=(), duration=0.6)
    assert max(abs(r[3]) for r in rows) == pytest.approx(CURRENT_LIMIT)  # it does saturate
    overshoot = max(r[2] for r in rows) - target
    assert overshoot < math.radians(0.15 * 720.0)  # anti-windup: < 15 % overshoot after saturation
    assert all(abs(r[2] - target) < math.radians(5.0) for r in _window(rows, 0.4, 0.6))


def test_design_validation():
    with pytest.raises(ValueError):
        design(0.0, KT, TS, 10.0, 100.0)
    with pytest.raises(ValueError):
        design(J_TOTAL, KT, TS, 100.0, 100.0)  # wc * ts > 0.3


def test_split_per_mode():
    assert split_demand(40.0, Mode.DUAL) == (20.0, 20.0)
    assert split_demand(40.0, Mode.SINGLE_ECU1) == (40.0, 0.0)
    assert split_demand(40.0, Mode.SINGLE_ECU2) == (0.0, 40.0)
    assert split_demand(40.0, Mode.SAFE_STOP) == (0.0, 0.0)
    assert split_demand(40.0, Mode.SINGLE_ECU2, faulty_share=0.25) == (10.0, 30.0)


def test_splitter_hands_over_along_the_log_curve():
    sp = DemandSplitter(transfer_s=0.05, n_steps=11)
    assert sp.split(40.0, 0.1) == (20.0, 20.0, 0)
    sp.set_mode(Mode.SINGLE_ECU1, 0.2)  # motor 2 faulty
    iq1, iq2, step = sp.split(40.0, 0.2)
    assert (iq1, iq2, step) == (20.0, 20.0, 0)
    previous = iq2
    for k in range(1, 60):
        iq1, iq2, step = sp.split(40.0, 0.2 + k * 1e-3)
        assert iq1 + iq2 == pytest.approx(40.0) and iq2 <= previous + 1e-12
        previous = iq2
    assert (iq1, iq2, step) == (40.0, 0.0, 11)
    sp.set_mode(Mode.SAFE_STOP, 0.3)
    assert sp.split(40.0, 0.3)[:2] == (0.0, 0.0)
