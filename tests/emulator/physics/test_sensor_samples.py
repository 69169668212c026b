"""Noisy sensor samples are Python floats (the trace writes them with repr: np.float64 would not parse), and
the noise drawn in blocks is the noise of one draw per sample."""

from __future__ import annotations

from dataclasses import astuple

import numpy as np

from emulator.physics.parameters import SensorParams
from emulator.physics.sensors import MotorSensors, VehicleSensors


def test_noisy_samples_without_quantisation_are_python_floats():
    params = SensorParams(
        current_noise_a=0.1, speed_noise_rad_s=0.01, rack_noise_m=1e-5, delta_f_noise_rad=1e-4
    )
    motor = MotorSensors(params, pole_pairs=4, rng=np.random.default_rng(1)).sample(1.0, -0.5, -0.5, 0.3, 2.0)
    vehicle = VehicleSensors(params, rng=np.random.default_rng(1)).sample(0.01, 0.02, 16.7, 0.1, 0.0, 0.0)
    for value in (*motor, *astuple(vehicle)):
        assert type(value) is float, (value, type(value))
    assert motor.ia != 1.0  # the noise is there


def _one_draw_per_sample(params, rng, ia, ib, ic, theta_m, omega_m):
    """The sensor model written out with one `standard_normal(4)` per sample (the definition)."""
    noise = rng.standard_normal(4).tolist()
    measured = []
    for k, true in enumerate((ia, ib, ic)):
        value = params.current_gain[k] * true + params.current_offset_a[k] + params.current_noise_a * noise[k]
        measured.append(round(value / params.current_lsb_a) * params.current_lsb_a)
    if params.current_shunts == 2:
        measured[2] = -measured[0] - measured[1]
    lsb = 2.0 * np.pi / params.encoder_counts_per_rev
    theta_q = np.floor(theta_m / lsb) * lsb
    return (
        *measured,
        float((4 * theta_q) % (2.0 * np.pi)),
        omega_m + params.speed_noise_rad_s * noise[3],
        theta_q,
    )


def test_block_drawn_noise_equals_one_draw_per_sample(monkeypatch):
    """Across several noise blocks: every sample equal to the one-draw-per-sample model, bit for bit."""
    from emulator.physics import sensors

    monkeypatch.setattr(sensors, "NOISE_BLOCK_SAMPLES", 7)
    params = SensorParams(
        current_noise_a=0.1,
        speed_noise_rad_s=0.01,
        current_lsb_a=0.01,
        current_shunts=2,
        current_gain=(1.01, 0.99, 1.0),
        current_offset_a=(0.02, -0.01, 0.0),
        encoder_counts_per_rev=4096,
    )
    model = MotorSensors(params, pole_pairs=4, rng=np.random.default_rng(3))
    reference = np.random.default_rng(3)
    for n in range(30):
        inputs = (1.0 + 0.1 * n, -0.5, -0.5 - 0.1 * n, 0.3 + 0.01 * n, 2.0 - 0.2 * n)
        got = tuple(model.sample(*inputs))
        assert got == _one_draw_per_sample(params, reference, *inputs), n


def test_compiled_and_plain_python_sensor_kernels_agree_bit_for_bit():
    """`motor_sense` (the plant's per-io-sample call) compiled and as plain Python: the same floats, zero
    signs included, for ideal, quantised, two-shunt and noisy sensor models."""
    import math

    from emulator.physics import kernels
    from emulator.physics._jit import reference_kernels

    plain = reference_kernels()
    rng = np.random.default_rng(11)
    models = [
        SensorParams(),
        SensorParams(current_lsb_a=0.0123, encoder_counts_per_rev=1000, current_shunts=2),
        SensorParams(
            current_noise_a=0.05,
            speed_noise_rad_s=0.1,
            current_lsb_a=0.01,
            current_gain=(1.01, 0.99, 1.0),
            current_offset_a=(0.01, -0.02, 0.0),
            encoder_counts_per_rev=4096,
        ),
    ]
    for params in models:
        sensors = MotorSensors(params, pole_pairs=4, rng=np.random.default_rng(1))
        for _ in range(500):
            elec = rng.uniform(-60.0, 60.0, (2, 2))
            mech = rng.uniform(-200.0, 200.0, kernels.N_MECH)
            if rng.random() < 0.1:
                elec[1] = (0.0, -0.0)
            noise = tuple(rng.standard_normal(4).tolist())
            args = (1, elec, mech, sensors.params, sensors.noisy, *noise)
            compiled, reference = kernels.motor_sense(*args), plain.motor_sense(*args)
            assert [type(v) for v in reference] == [float] * 6
            assert [(v, math.copysign(1.0, v)) for v in compiled] == [
                (v, math.copysign(1.0, v)) for v in reference
            ]
