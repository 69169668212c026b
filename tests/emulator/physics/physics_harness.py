"""Shared drives for the physics tests: open-loop voltage feed-forward at an imposed speed.

The rotor speed is imposed by giving both rotors a huge inertia (1e3 kg m^2): over the 0.1-0.2 s runs the
speed changes by far less than 0.1 %. Duties come from a sine-triangle modulation of the steady-state dq
voltage (id = 0, iq = iq_a) evaluated at the middle of each PWM period, so the averaged and the
switch-level model get exactly the same duty sequence.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from emulator.physics.parameters import PlantParams
from emulator.physics.plant import Plant

SQRT3 = math.sqrt(3.0)


def constant_speed_params(model: str = "averaged", **plant_fields) -> PlantParams:
    base = PlantParams(model=model, **plant_fields)
    return replace(base, motor1=replace(base.motor1, J=1e3), motor2=replace(base.motor2, J=1e3))


def feedforward_duties(
    params: PlantParams, theta_e: float, omega_e: float, iq_a: float, vd_extra: float = 0.0
) -> tuple[float, float, float]:
    m = params.motor1
    vd = -omega_e * m.Lq * iq_a + vd_extra
    vq = m.R * iq_a + omega_e * m.psi_f
    c, s = math.cos(theta_e), math.sin(theta_e)
    valpha = c * vd - s * vq
    vbeta = s * vd + c * vq
    vdc = params.inverter.vdc
    phase = (valpha, -0.5 * valpha + 0.5 * SQRT3 * vbeta, -0.5 * valpha - 0.5 * SQRT3 * vbeta)
    return tuple(min(1.0, max(0.0, 0.5 + v / vdc)) for v in phase)


def run_open_loop(
    params: PlantParams, speed_rad_s: float, iq_a: float, duration_s: float, open_mask: int = 0, seed: int = 0
) -> dict[str, np.ndarray]:
    """Drive motor 1 (and motor 2 healthy with the same duties) for duration_s, one step per PWM period;
    returns per-period samples of motor 1 (t, id, iq, ia, ib, ic) taken at period starts."""
    plant = Plant(params, seed)
    p = params.motor1.pole_pairs
    omega_e = p * speed_rad_s
    plant.set_state(motor_speed_rad_s=speed_rad_s, iq_a=(iq_a, iq_a))
    if open_mask:
        plant.set_gate_open(1, open_mask)
    period = 1.0 / params.inverter.pwm_hz
    n = int(round(duration_s / period))
    out = {key: np.zeros(n) for key in ("t", "id", "iq", "ia", "ib", "ic", "theta_e")}
    for k in range(n):
        theta_mid = p * plant.motor_angle(1) + 0.5 * omega_e * period
        duties = feedforward_duties(params, theta_mid, omega_e, iq_a)
        plant.step(duties, True, duties, True, 0.0, 0.0, period)
        i_d, i_q = plant.currents(1)
        ia, ib, ic = plant.phase_currents(1)
        for key, value in (
            ("t", plant.t_s),
            ("id", i_d),
            ("iq", i_q),
            ("ia", ia),
            ("ib", ib),
            ("ic", ic),
            ("theta_e", p * plant.motor_angle(1)),
        ):
            out[key][k] = value
    return out


def harmonics(samples: np.ndarray, theta_e: np.ndarray) -> tuple[float, float, float]:
    """(DC, fundamental amplitude, 2nd-harmonic amplitude) of samples against the electrical angle, over
    the whole number of electrical periods at the end of the record."""
    turns = (theta_e - theta_e[0]) / (2 * math.pi)
    whole = math.floor(turns[-1])
    if whole < 1:
        raise ValueError("record shorter than one electrical period")
    keep = turns > turns[-1] - whole
    x, th = samples[keep], theta_e[keep]
    dc = float(np.mean(x))
    h1 = 2 * abs(np.mean(x * np.exp(-1j * th)))
    h2 = 2 * abs(np.mean(x * np.exp(-2j * th)))
    return dc, float(h1), float(h2)
