"""PMSM and inverter physics: steady-state dq equations, power balance, symmetry, the 0.75 mismatch and
the uncontrolled rectifier."""

import math
from dataclasses import replace

import numpy as np
import pytest

from emulator.physics.parameters import PlantParams, VehicleParams
from emulator.physics.plant import Plant
from tests.emulator.physics.physics_harness import SQRT3, constant_speed_params


def _duties_from_dq(params, theta_e, vd, vq):
    c, s = math.cos(theta_e), math.sin(theta_e)
    va, vb = c * vd - s * vq, s * vd + c * vq
    phase = (va, -0.5 * va + 0.5 * SQRT3 * vb, -0.5 * va - 0.5 * SQRT3 * vb)
    return tuple(0.5 + v / params.inverter.vdc for v in phase)


@pytest.mark.parametrize("model", ["averaged", "switching"])
@pytest.mark.parametrize("Ld", [3.95e-4, 2.5e-4])
def test_steady_state_satisfies_dq_voltage_equations(model, Ld):
    """Constant speed, constant dq voltage: after 25 tau_e the applied (period-averaged) dq voltages equal
    R i - we Lq iq and R iq + we (Ld id + psi_f) within 1 % of |v|."""
    params = constant_speed_params(model)
    params = replace(params, motor1=replace(params.motor1, Ld=Ld), motor2=replace(params.motor2, Ld=Ld))
    m = params.motor1
    speed = 60.0
    omega_e = m.pole_pairs * speed
    plant = Plant(params, 0)
    plant.set_state(motor_speed_rad_s=speed)
    period = 1.0 / params.inverter.pwm_hz
    vd_cmd, vq_cmd = -12.0, 45.0
    for _ in range(200):  # 10 ms = 25 tau_e
        theta_mid = m.pole_pairs * plant.motor_angle(1) + 0.5 * omega_e * period
        duties = _duties_from_dq(params, theta_mid, vd_cmd, vq_cmd)
        i0 = plant.currents(1)
        plant.step(duties, True, duties, True, 0.0, 0.0, period)
    i1 = plant.currents(1)
    i_d, i_q = 0.5 * (i0[0] + i1[0]), 0.5 * (i0[1] + i1[1])
    avg = plant.last_step_averages(1)
    vd_model = m.R * i_d - omega_e * m.Lq * i_q
    vq_model = m.R * i_q + omega_e * (m.Ld * i_d + m.psi_f)
    magnitude = math.hypot(avg["vd"], avg["vq"])
    assert abs(i_q) > 5.0 and abs(i_d) > 1.0  # a real operating point, both axes loaded
    assert abs(avg["vd"] - vd_model) <= 0.01 * magnitude
    assert abs(avg["vq"] - vq_model) <= 0.01 * magnitude
    # and the commanded voltage was applied (linear modulation, healthy inverter)
    assert avg["vd"] == pytest.approx(vd_cmd, abs=0.01 * magnitude)
    assert avg["vq"] == pytest.approx(vq_cmd, abs=0.01 * magnitude)


def _energy_run(params, steps, dq_cmd, ext):
    """Step the plant one substep at a time; return the energy terms (J) from the trace values."""
    plant = Plant(params, 0)
    h = params.substep_s
    mech = params.mechanics
    ratio = mech.G / mech.r_p
    m_eff = mech.M_r + 2 * mech.J_fw / mech.r_L**2
    b_eff = mech.B_r + 2 * mech.B_fw / mech.r_L**2
    f_coulomb = mech.F_r + 2 * mech.T_fw / mech.r_L
    motors = (params.motor1, params.motor2)
    stiff = (mech.K_m1, mech.K_m2)
    damp = (mech.c_m1, mech.c_m2)

    def stored(tv):
        mag = sum(
            0.75 * (mo.Ld * tv[f"m{i}_id"] ** 2 + mo.Lq * tv[f"m{i}_iq"] ** 2)
            for i, mo in zip((1, 2), motors)
        )
        kin = sum(0.5 * mo.J * tv[f"m{i}_omega_m"] ** 2 for i, mo in zip((1, 2), motors))
        kin += 0.5 * m_eff * tv["rack_v"] ** 2
        pot = sum(0.5 * k * (tv[f"m{i}_theta_m"] - ratio * tv["rack_x"]) ** 2 for i, k in zip((1, 2), stiff))
        return mag, kin + pot

    def dissipation_rate(tv):
        p = sum(mo.B * tv[f"m{i}_omega_m"] ** 2 for i, mo in zip((1, 2), motors))
        p += sum(c * (tv[f"m{i}_omega_m"] - ratio * tv["rack_v"]) ** 2 for i, c in zip((1, 2), damp))
        v = tv["rack_v"]
        p += b_eff * v * v + f_coulomb * math.tanh(v / mech.friction_speed_mps) * v
        return p

    e = dict(input=0.0, copper=0.0, damping=0.0, external=0.0)
    before = plant.trace_values()
    mag0, mech0 = stored(before)
    for k in range(steps):
        duties = []
        for i, mo in zip((1, 2), motors):
            theta_mid = mo.pole_pairs * (before[f"m{i}_theta_m"] + 0.5 * h * before[f"m{i}_omega_m"])
            duties.append(_duties_from_dq(params, theta_mid, *dq_cmd(k * h, i)))
        plant.step(duties[0], True, duties[1], True, ext[0], ext[1], h)
        after = plant.trace_values()
        for i, mo in zip((1, 2), motors):
            pre = f"m{i}_"
            i_d = 0.5 * (before[pre + "id"] + after[pre + "id"])
            i_q = 0.5 * (before[pre + "iq"] + after[pre + "iq"])
            sq = 0.5 * (
                before[pre + "id"] ** 2
                + after[pre + "id"] ** 2
                + before[pre + "iq"] ** 2
                + after[pre + "iq"] ** 2
            )
            e["input"] += 1.5 * (after[pre + "vd"] * i_d + after[pre + "vq"] * i_q) * h
            e["copper"] += 1.5 * mo.R * sq * h
            e["external"] += ext[i - 1] * 0.5 * (before[pre + "omega_m"] + after[pre + "omega_m"]) * h
        e["damping"] += 0.5 * (dissipation_rate(before) + dissipation_rate(after)) * h
        before = after
    mag1, mech1 = stored(before)
    e["magnetic"] = mag1 - mag0
    e["mechanical"] = mech1 - mech0
    return e


def test_power_balance_over_a_dynamic_run():
    """Electrical input = copper loss + mechanical output (damping, friction, external load) + change of
    the stored magnetic, kinetic and spring energy, within 1 % of the input energy."""
    params = PlantParams(vehicle=VehicleParams(speed_mps=0.0))  # standstill: no aligning moment

    def dq_cmd(t, motor):
        vq = 60.0 if t < 0.06 else (-30.0 if t < 0.08 else 70.0)
        return (-5.0 if motor == 1 else 0.0), vq * (1.0 if motor == 1 else 0.8)

    e = _energy_run(params, 3000, dq_cmd, (3.0, 1.0))  # 0.15 s
    out = e["copper"] + e["damping"] + e["external"] + e["magnetic"] + e["mechanical"]
    assert e["input"] > 5.0 and e["mechanical"] > 0.05 * e["input"] and e["external"] > 0.05 * e["input"]
    assert abs(e["input"] - out) <= 0.01 * e["input"]


def test_identical_motors_give_identical_currents():
    plant = Plant(PlantParams(), 0)
    params = plant.params
    for k in range(300):
        theta = params.motor1.pole_pairs * plant.motor_angle(1)
        duties = _duties_from_dq(params, theta, 0.0, 30.0 if k < 150 else -10.0)
        plant.step(duties, True, duties, True, 2.0, 2.0, 1e-3 / 4)
        np.testing.assert_allclose(plant.currents(1), plant.currents(2), atol=1e-9)
        assert plant.motor_angle(1) == pytest.approx(plant.motor_angle(2), abs=1e-12)
    assert abs(plant.currents(1)[1]) > 1.0 and abs(plant.motor_speed(1)) > 10.0  # it really moved


def test_mismatch_keeps_tau_and_raises_dc_gain():
    """Motor 1 with R, L (and J) x 0.75: the electrical time constant L/R is unchanged, the steady current
    for the same voltage is 4/3 larger (d-axis voltage step at standstill, no torque with Ld = Lq)."""
    base = PlantParams()
    params = replace(base, motor1=base.motor1.scaled(0.75))
    plant = Plant(params, 0)
    duties = _duties_from_dq(params, 0.0, 10.0, 0.0)
    dt = 1e-5
    t, i1, i2 = [], [], []
    for _k in range(400):  # 4 ms = 10 tau
        plant.step(duties, True, duties, True, 0.0, 0.0, dt)
        t.append(plant.t_s)
        i1.append(plant.currents(1)[0])
        i2.append(plant.currents(2)[0])
    t, i1, i2 = map(np.array, (t, i1, i2))

    def tau_and_gain(i):
        final = i[-1]
        early = i < 0.9 * final
        slope = np.polyfit(t[early], np.log(1 - i[early] / final), 1)[0]
        return -1.0 / slope, final

    tau1, g1 = tau_and_gain(i1)
    tau2, g2 = tau_and_gain(i2)
    expected_tau = base.motor1.Ld / base.motor1.R
    assert tau1 == pytest.approx(expected_tau, rel=0.01)
    assert tau2 == pytest.approx(expected_tau, rel=0.01)
    assert g1 / g2 == pytest.approx(4.0 / 3.0, rel=0.01)
    assert g2 == pytest.approx(10.0 / base.motor1.R, rel=0.01)
    assert abs(plant.motor_speed(1)) < 1e-6  # no torque was produced


def _rectifier_torque(model, speed):
    params = constant_speed_params(model)
    plant = Plant(params, 0)
    plant.set_state(motor_speed_rad_s=speed)
    period = 1.0 / params.inverter.pwm_hz
    torques, powers = [], []
    for _ in range(1200):  # 60 ms
        plant.step((0.5,) * 3, False, (0.5,) * 3, False, 0.0, 0.0, period)
        avg = plant.last_step_averages(1)
        i_d, i_q = plant.currents(1)
        torques.append(avg["torque"])
        powers.append(1.5 * (avg["vd"] * i_d + avg["vq"] * i_q))
    return np.mean(torques[400:]), np.mean(powers[400:]), plant


def test_gates_off_is_a_diode_rectifier_that_brakes():
    """All gates low: above the speed where the line-line EMF peak exceeds vdc
    (sqrt(3) p w psi_f = vdc -> 173 rad/s) the diodes conduct and brake; below it no current flows."""
    m = PlantParams().motor1
    threshold = PlantParams().inverter.vdc / (SQRT3 * m.pole_pairs * m.psi_f)
    assert threshold == pytest.approx(173.2, abs=0.1)
    t_avg, p_avg, _ = _rectifier_torque("averaged", 250.0)
    t_ref, p_ref, _ = _rectifier_torque("switching", 250.0)
    assert t_avg < -1.0 and p_avg < -250.0  # braking torque, power flows into the DC link
    assert t_avg == pytest.approx(t_ref, rel=0.02)
    _, _, below = _rectifier_torque("averaged", 0.9 * threshold)
    assert max(abs(i) for i in below.phase_currents(1)) < 1e-9


def test_rectifier_limits_a_back_driven_motor_to_the_threshold_speed():
    """Gates off, both shafts driven by -2 N m each: the motors speed up until the rectifier brakes and
    settle just above the conduction threshold."""
    plant = Plant(PlantParams(vehicle=VehicleParams(speed_mps=0.0)), 0)
    for _ in range(400):
        plant.step((0.5,) * 3, False, (0.5,) * 3, False, -2.0, -2.0, 1e-3)
    m = plant.params.motor1
    threshold = plant.params.inverter.vdc / (SQRT3 * m.pole_pairs * m.psi_f)
    speeds = []
    for _ in range(100):
        plant.step((0.5,) * 3, False, (0.5,) * 3, False, -2.0, -2.0, 1e-3)
        speeds.append(plant.motor_speed(1))
    assert threshold < min(speeds) and max(speeds) < 1.1 * threshold
    assert np.ptp(speeds) < 0.01 * threshold  # settled
