"""Clarke/Park round trips, SVPWM duties and averages, the d-priority limit, and FOC on a dq motor."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.current_loops.plant_model import MotorNominal
from controllers.foc import (
    FocConfig,
    FocCurrentControl,
    clarke,
    inverse_clarke,
    inverse_park,
    limit_dq_voltage,
    park,
)
from controllers.svpwm import svpwm_duties

finite = st.floats(-100.0, 100.0)
angle = st.floats(-20.0, 20.0)


@given(finite, finite, angle)
def test_park_round_trip(a, b, th):
    d, q = park(a, b, th)
    a2, b2 = inverse_park(d, q, th)
    assert a2 == pytest.approx(a, abs=1e-9) and b2 == pytest.approx(b, abs=1e-9)


@given(finite, finite)
def test_clarke_round_trip(a, b):
    ia, ib, ic = inverse_clarke(a, b)
    assert ia + ib + ic == pytest.approx(0.0, abs=1e-9)
    a2, b2 = clarke(ia, ib, ic)
    assert a2 == pytest.approx(a, abs=1e-9) and b2 == pytest.approx(b, abs=1e-9)


@given(st.floats(0.0, 50.0), angle)
def test_balanced_set_gives_constant_dq(amplitude, th):
    # ia = I cos(th + pi/2) ... is a pure q current of amplitude I at rotor angle th (amplitude-invariant)
    ia, ib, ic = (amplitude * math.cos(th + math.pi / 2 - k * 2 * math.pi / 3) for k in range(3))
    d, q = park(*clarke(ia, ib, ic), th)
    assert d == pytest.approx(0.0, abs=1e-9) and q == pytest.approx(amplitude, abs=1e-9)


@settings(max_examples=300)
@given(st.floats(0.0, 1.0), st.floats(-math.pi, math.pi), st.floats(24.0, 150.0))
def test_svpwm_duties_reproduce_phase_voltages(frac, th, vdc):
    vmax = vdc / math.sqrt(3.0)
    va, vb = frac * vmax * math.cos(th), frac * vmax * math.sin(th)
    duties = svpwm_duties(va, vb, vdc)
    assert all(0.0 <= d <= 1.0 for d in duties)
    mean = sum(duties) / 3.0
    for d, v in zip(duties, inverse_clarke(va, vb)):
        assert vdc * (d - mean) == pytest.approx(v, abs=1e-9 * vdc)


def test_svpwm_at_the_linear_limit_touches_both_rails():
    vdc = 48.0
    vmax = vdc / math.sqrt(3.0)  # the inscribed circle touches the hexagon at 30 deg from a vertex
    duties = svpwm_duties(vmax * math.cos(math.pi / 6), vmax * math.sin(math.pi / 6), vdc)
    assert max(duties) == pytest.approx(1.0, abs=1e-12) and min(duties) == pytest.approx(0.0, abs=1e-12)


def test_dq_limit_gives_d_priority():
    vd, vq = limit_dq_voltage(20.0, 30.0, 25.0)
    assert vd == 20.0 and vq == pytest.approx(15.0)
    vd, vq = limit_dq_voltage(-40.0, 5.0, 25.0)
    assert vd == -25.0 and vq == 0.0
    assert limit_dq_voltage(3.0, -4.0, 25.0) == (3.0, -4.0)


@pytest.mark.parametrize("kind", ["pi", "hinf", "stsmc", "sade-stsmc"])
def test_foc_tracks_iq_on_a_spinning_dq_motor(kind):
    """dq motor (ZOH per tick, cross-coupling and back-EMF included) at 150 rad/s electrical,
    one-tick delay, duties -> phase voltages via the SVPWM average: iq settles at the reference, id at 0."""
    ts, vdc, we = 1e-4, 48.0, 150.0  # vq = 9.6 V + 10.5 V back-EMF, inside the 27.7 V limit
    m = MotorNominal()
    foc = FocCurrentControl(FocConfig(kind, m, ts, vdc_v=vdc, stsmc_discretisation="implicit"))
    i_d = i_q = 0.0
    theta = 0.0
    pending = (0.5, 0.5, 0.5)
    sub = 20
    h = ts / sub
    for _k in range(400):
        ia, ib, ic = inverse_clarke(*inverse_park(i_d, i_q, theta))
        out = foc.step(ia, ib, ic, theta, we, 10.0)
        duties, pending = pending, (out.duty_a, out.duty_b, out.duty_c)
        mean = sum(duties) / 3.0
        va, vb, vc = (vdc * (d - mean) for d in duties)
        for _ in range(sub):  # explicit sub-stepping of the dq equations inside the tick
            v_d, v_q = park(*clarke(va, vb, vc), theta)
            did = (v_d - m.r_ohm * i_d + we * m.lq_h * i_q) / m.ld_h
            diq = (v_q - m.r_ohm * i_q - we * (m.ld_h * i_d + m.psi_f_wb)) / m.lq_h
            i_d += h * did
            i_q += h * diq
            theta += we * h
    assert i_q == pytest.approx(10.0, abs=0.15)
    assert i_d == pytest.approx(0.0, abs=0.15)
