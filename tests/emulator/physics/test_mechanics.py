"""Drive train: exact discretisation, gear twist, convergence under substep halving, compiled kernels
equal to the pure-Python reference."""

import math

import numpy as np
import pytest

from emulator.physics import mechanics
from emulator.physics._jit import is_compiled, reference_kernels
from emulator.physics.parameters import PlantParams
from emulator.physics.plant import Plant
from tests.emulator.physics.physics_harness import SQRT3


def _duties(params, theta_e, vd, vq):
    c, s = math.cos(theta_e), math.sin(theta_e)
    va, vb = c * vd - s * vq, s * vd + c * vq
    phase = (va, -0.5 * va + 0.5 * SQRT3 * vb, -0.5 * va - 0.5 * SQRT3 * vb)
    return tuple(0.5 + v / params.inverter.vdc for v in phase)


def test_numpy_expm_matches_scipy():
    scipy_linalg = pytest.importorskip("scipy.linalg")
    p = PlantParams()
    A, B = mechanics.continuous_matrices(p.motor1, p.motor2, p.mechanics)
    for h in (1e-5, 5e-5, 1e-3):
        aug = np.zeros((9, 9))
        aug[:6, :6], aug[:6, 6:] = A, B
        ref = scipy_linalg.expm(aug * h)
        Ad, Bd = mechanics.discretise(A, B, h)
        np.testing.assert_allclose(Ad, ref[:6, :6], rtol=1e-9, atol=1e-12 * np.abs(ref[:6, :6]).max())
        np.testing.assert_allclose(Bd, ref[:6, 6:], rtol=1e-9, atol=1e-12 * np.abs(ref[:6, 6:]).max())


def test_discrete_mechanics_is_stable_and_has_the_stiff_modes():
    """The anti-phase rotor mode (sqrt(K/J) = 447 rad/s) and the fast, overdamped rack-side mode (the light
    rack between two stiff gears, |lambda| > 1e4 1/s) are there, and the exact discretisation keeps every
    eigenvalue inside the unit circle (rigid-body mode at 1)."""
    p = PlantParams()
    A, B = mechanics.continuous_matrices(p.motor1, p.motor2, p.mechanics)
    freqs = np.abs(np.linalg.eigvals(A).imag)
    anti = math.sqrt(p.mechanics.K_m1 / p.motor1.J)
    assert np.any(np.abs(freqs - anti) < 0.1 * anti)
    assert np.abs(np.linalg.eigvals(A)).max() > 1e4
    Ad, _ = mechanics.discretise(A, B, 50e-6)
    radius = np.abs(np.linalg.eigvals(Ad))
    assert radius.max() <= 1.0 + 1e-9


def test_gear_twist_matches_the_load_difference():
    """Motor 1 loaded with 10 N m, motor 2 with none, the same q voltage on both: in steady state the two
    rotors differ by (T_g1 - T_g2)/K_m = ((T_e1 - 10) - T_e2)/K_m within 2 %, and the transient never
    exceeds twice that static twist (a damped spring under a step)."""
    params = PlantParams()
    plant = Plant(params, 0)
    K = params.mechanics.K_m1
    twist = []
    for _ in range(400):
        for _ in range(4):
            theta = params.motor1.pole_pairs * plant.motor_angle(1)
            theta2 = params.motor2.pole_pairs * plant.motor_angle(2)
            plant.step(
                _duties(params, theta, 0.0, 40.0),
                True,
                _duties(params, theta2, 0.0, 40.0),
                True,
                10.0,
                0.0,
                0.25e-3,
            )
        twist.append(plant.motor_angle(1) - plant.motor_angle(2))
    expected = ((plant.electromagnetic_torque(1) - 10.0) - plant.electromagnetic_torque(2)) / K
    assert abs(expected) > 0.005  # a measurable twist (rad)
    assert twist[-1] == pytest.approx(expected, rel=0.02)
    assert max(abs(x) for x in twist) <= 2.0 * abs(expected)
    assert plant.motor_speed(1) > 20.0


def _dynamic_trace(substep, kernels=None, model="averaged", ticks=150):
    params = PlantParams(substep_s=substep, model=model)
    plant = Plant(params, 0, kernels=kernels)
    rows = []
    for k in range(ticks):
        t = k * 1e-3
        vq = 50.0 if t < 0.06 else -20.0
        theta = params.motor1.pole_pairs * plant.motor_angle(1)
        d = _duties(params, theta + 0.5 * params.motor1.pole_pairs * plant.motor_speed(1) * 1e-3, 0.0, vq)
        ext = 10.0 if t >= 0.03 else 0.0
        plant.step(d, True, d, True, ext, 0.5 * ext, 1e-3)
        if k == 100:
            plant.set_gate_open(1, 0b000001)
        tv = plant.trace_values()
        rows.append([tv["m1_iq"], tv["m2_iq"], tv["m1_theta_m"], tv["rack_x"], tv["m1_omega_m"]])
    return np.array(rows)


def test_halving_the_substep_converges():
    """1 ms ticks, voltage steps, load steps and an S1 fault at 0.1 s: halving the substep from 50 to 25 us
    changes iq by < 1 % of rated current and theta_m by < 2e-3 rad over the run, and the change shrinks by at
    least 0.6 per further halving. Measured: 0.215 A / 1.26e-3 rad, then 0.104 A, 0.051 A: first order in the
    substep (the electrical step freezes the speed over a substep), largest at the 0.06 s voltage reversal
    where iq swings by ~80 A within a few ms."""
    rated = PlantParams().motor1.rated_current_a
    a, b, c = (_dynamic_trace(h) for h in (50e-6, 25e-6, 12.5e-6))
    d_ab = np.abs(a - b).max(axis=0)
    d_bc = np.abs(b - c).max(axis=0)
    assert d_ab[0] < 0.01 * rated and d_ab[1] < 0.01 * rated
    assert d_ab[2] < 2e-3
    assert d_bc[0] < 0.6 * d_ab[0] and d_bc[2] < 0.6 * d_ab[2]
    assert np.abs(a[:, 4]).max() > 20.0  # it really moved


def test_compiled_kernels_equal_the_pure_python_reference():
    compiled = _dynamic_trace(50e-6, ticks=40)
    reference = _dynamic_trace(50e-6, kernels=reference_kernels(), ticks=40)
    np.testing.assert_allclose(compiled, reference, rtol=1e-9, atol=1e-9)


def test_switch_level_compiled_equals_reference():
    compiled = _dynamic_trace(50e-6, model="switching", ticks=3)
    reference = _dynamic_trace(50e-6, kernels=reference_kernels(), model="switching", ticks=3)
    np.testing.assert_allclose(compiled, reference, rtol=1e-9, atol=1e-9)


def test_the_default_kernels_are_compiled_when_numba_is_installed():
    pytest.importorskip("numba")
    from emulator.physics import kernels

    assert is_compiled(kernels)
    assert not is_compiled(reference_kernels())
