"""Noisy sensor samples are Python floats (the trace writes them with repr: np.float64 would not parse)."""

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
    for value in (*astuple(motor), *astuple(vehicle)):
        assert type(value) is float, (value, type(value))
    assert motor.ia != 1.0  # the noise is there
