"""Sensor models: what the ECUs and the supervisor read from the plant. Defaults are ideal.

Each motor and the vehicle have their own random stream (spawned from the plant seed with
``numpy.random.SeedSequence``), so the samples of one do not depend on how often the others are read.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from emulator.physics.parameters import SensorParams

TWO_PI = 2.0 * math.pi


class MotorSample(NamedTuple):
    """One motor's sensor sample (SI). A tuple: one is made per motor and io period (20 kHz), and a frozen
    dataclass's `__init__` cost twice as much."""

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


#: motor sensor samples whose noise one `standard_normal` call draws (the same values in the same order as
#: one call per sample: a Generator's normals are a plain sequence of its stream): 0.9 us per sample less
NOISE_BLOCK_SAMPLES = 1024


class MotorSensors:
    """Shunts, encoder and speed of one motor."""

    def __init__(self, params: SensorParams, pole_pairs: int, rng: np.random.Generator):
        self._p = params
        self._pole_pairs = pole_pairs
        self._rng = rng
        self._angle_lsb = TWO_PI / params.encoder_counts_per_rev if params.encoder_counts_per_rev else 0.0
        self._noisy = bool(params.current_noise_a or params.speed_noise_rad_s)
        self._noise: list[float] = []  # drawn, not yet used: 4 per sample (shunts a b c, speed)
        self._noise_at = 0

    def _next_noise(self) -> tuple[float, float, float, float]:
        at = self._noise_at
        if at == len(self._noise):
            # .tolist(): Python floats, so that a noisy sample is a float in frames and the trace
            self._noise = self._rng.standard_normal(4 * NOISE_BLOCK_SAMPLES).tolist()
            at = 0
        self._noise_at = at + 4
        noise = self._noise
        return noise[at], noise[at + 1], noise[at + 2], noise[at + 3]

    def sample(self, ia: float, ib: float, ic: float, theta_m: float, omega_m: float) -> MotorSample:
        p = self._p
        gain, offset, lsb = p.current_gain, p.current_offset_a, p.current_lsb_a
        a = gain[0] * ia + offset[0]
        b = gain[1] * ib + offset[1]
        c = gain[2] * ic + offset[2]
        if self._noisy:
            na, nb, nc, ns = self._next_noise()
            sigma = p.current_noise_a
            a += sigma * na
            b += sigma * nb
            c += sigma * nc
            speed = omega_m + p.speed_noise_rad_s * ns
        else:
            speed = omega_m + 0.0
        if lsb > 0.0:
            a = round(a / lsb) * lsb
            b = round(b / lsb) * lsb
            c = round(c / lsb) * lsb
        if p.current_shunts == 2:
            c = -a - b
        if self._angle_lsb:
            theta_q = math.floor(theta_m / self._angle_lsb) * self._angle_lsb
        else:
            theta_q = theta_m
        return MotorSample(a, b, c, (self._pole_pairs * theta_q) % TWO_PI, speed, theta_q)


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
