"""Sensor models: what the ECUs and the supervisor read from the plant. Defaults are ideal.

Each motor and the vehicle have their own random stream (spawned from the plant seed with
``numpy.random.SeedSequence``), so the samples of one do not depend on how often the others are read.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType
from typing import NamedTuple

import numpy as np

from emulator.physics import kernels as compiled_kernels
from emulator.physics.parameters import SensorParams

TWO_PI = compiled_kernels.TWO_PI
_NO_NOISE = (0.0, 0.0, 0.0, 0.0)
#: `tuple.__new__(MotorSample, values)`: a sample without the named tuple's Python-level `__new__` frame
_tuple_new = tuple.__new__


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
    """Shunts, encoder and speed of one motor (the model: `kernels.sensor_reading`)."""

    def __init__(
        self,
        params: SensorParams,
        pole_pairs: int,
        rng: np.random.Generator,
        kernels: ModuleType | None = None,
    ):
        """`kernels`: the kernels module to compute with (default the compiled one)."""
        self._p = params
        self._pole_pairs = pole_pairs
        self._rng = rng
        self._k = kernels if kernels is not None else compiled_kernels
        angle_lsb = TWO_PI / params.encoder_counts_per_rev if params.encoder_counts_per_rev else 0.0
        #: the model's parameters in the kernels' S_* layout
        self.params = np.zeros(compiled_kernels.N_SENSOR)
        k = compiled_kernels
        for index, value in (
            (k.S_GAIN_A, params.current_gain[0]),
            (k.S_GAIN_B, params.current_gain[1]),
            (k.S_GAIN_C, params.current_gain[2]),
            (k.S_OFF_A, params.current_offset_a[0]),
            (k.S_OFF_B, params.current_offset_a[1]),
            (k.S_OFF_C, params.current_offset_a[2]),
            (k.S_NOISE, params.current_noise_a),
            (k.S_SPEED_NOISE, params.speed_noise_rad_s),
            (k.S_LSB, params.current_lsb_a),
            (k.S_SHUNTS, params.current_shunts),
            (k.S_ANGLE_LSB, angle_lsb),
            (k.S_POLE_PAIRS, pole_pairs),
        ):
            self.params[index] = value
        #: whether the model draws noise (`next_noise`)
        self.noisy = bool(params.current_noise_a or params.speed_noise_rad_s)
        self._noise: list[float] = []  # drawn, not yet used: 4 per sample (shunts a b c, speed)
        self._noise_at = 0

    def next_noise(self) -> tuple[float, float, float, float]:
        """The standard normals of the next sample (shunts a b c, speed): zeros for an ideal model."""
        if not self.noisy:
            return _NO_NOISE
        at = self._noise_at
        if at == len(self._noise):
            # .tolist(): Python floats, so that a noisy sample is a float in frames and the trace
            self._noise = self._rng.standard_normal(4 * NOISE_BLOCK_SAMPLES).tolist()
            at = 0
        self._noise_at = at + 4
        noise = self._noise
        return noise[at], noise[at + 1], noise[at + 2], noise[at + 3]

    def sample(self, ia: float, ib: float, ic: float, theta_m: float, omega_m: float) -> MotorSample:
        """The sample of the true phase currents (A), multi-turn angle (rad) and speed (rad/s)."""
        reading = self._k.sensor_reading(
            ia, ib, ic, theta_m, omega_m, self.params, self.noisy, *self.next_noise()
        )
        return _tuple_new(MotorSample, reading)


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
