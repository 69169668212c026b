"""Sensor models: what the ECUs and the supervisor read from the plant. Defaults are ideal.

Each motor and the vehicle have their own random stream (spawned from the plant seed with
``numpy.random.SeedSequence``), so the samples of one do not depend on how often the others are read.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from emulator.physics.parameters import SensorParams

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True, slots=True)
class MotorSample:
    """One motor's sensor sample (SI)."""

    ia: float  #: phase currents, A (ic = -ia - ib with two shunts)
    ib: float
    ic: float
    theta_e: float  #: electrical angle in [0, 2 pi), rad (from the quantised mechanical angle)
    omega_m: float  #: mechanical speed, rad/s
    theta_m: float  #: multi-turn mechanical angle, rad (same sign and zero as motor_angle_ref)


@dataclass(frozen=True, slots=True)
class VehicleSample:
    """Rack, wheel and vehicle sensors (SI)."""

    rack_x: float  #: rack position, m
    delta_f: float  #: front wheel angle, rad
    speed_mps: float  #: vehicle forward speed, m/s
    yaw_rate: float  #: rad/s
    lateral_position_m: float  #: lateral position of the centre of gravity, m (for the driver model)
    heading_rad: float  #: yaw angle, rad


def _quantise(value: float, lsb: float) -> float:
    return round(value / lsb) * lsb if lsb > 0.0 else value


class MotorSensors:
    """Shunts, encoder and speed of one motor."""

    def __init__(self, params: SensorParams, pole_pairs: int, rng: np.random.Generator):
        self._p = params
        self._pole_pairs = pole_pairs
        self._rng = rng
        self._angle_lsb = TWO_PI / params.encoder_counts_per_rev if params.encoder_counts_per_rev else 0.0

    def sample(self, ia: float, ib: float, ic: float, theta_m: float, omega_m: float) -> MotorSample:
        p = self._p
        # .tolist(): Python floats, so that a noisy sample is a float in frames and the trace (not np.float64)
        noise = self._rng.standard_normal(4).tolist() if (p.current_noise_a or p.speed_noise_rad_s) else None
        measured = []
        for k, true in enumerate((ia, ib, ic)):
            value = p.current_gain[k] * true + p.current_offset_a[k]
            if noise is not None:
                value += p.current_noise_a * noise[k]
            measured.append(_quantise(value, p.current_lsb_a))
        if p.current_shunts == 2:
            measured[2] = -measured[0] - measured[1]
        if self._angle_lsb:
            theta_q = math.floor(theta_m / self._angle_lsb) * self._angle_lsb
        else:
            theta_q = theta_m
        speed = omega_m + (p.speed_noise_rad_s * noise[3] if noise is not None else 0.0)
        return MotorSample(
            measured[0], measured[1], measured[2], (self._pole_pairs * theta_q) % TWO_PI, speed, theta_q
        )


class VehicleSensors:
    """Rack position, wheel angle and vehicle states."""

    def __init__(self, params: SensorParams, rng: np.random.Generator):
        self._p = params
        self._rng = rng

    def sample(
        self, rack_x: float, delta_f: float, speed: float, yaw_rate: float, y: float, psi: float
    ) -> VehicleSample:
        p = self._p
        if p.rack_noise_m or p.delta_f_noise_rad:
            noise = self._rng.standard_normal(2).tolist()
            rack_x += p.rack_noise_m * noise[0]
            delta_f += p.delta_f_noise_rad * noise[1]
        return VehicleSample(rack_x, delta_f, speed, yaw_rate, y, psi)
