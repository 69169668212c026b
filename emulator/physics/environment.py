"""Environment inputs of the plant node: steering-wheel angle requests and external load torques.

Sign and zero: a positive steering-wheel angle turns the motors positive; the supervisor's
``motor_angle_ref = STEERING_WHEEL_TO_MOTOR_RATIO * steering-wheel angle`` (45 deg -> 720 deg) is the motor
angle ``theta_m`` at zero gear twist, and ``delta_f = theta_m / 256`` with the default mechanics.

* :class:`SteeringStep`: the paper's angle step (t0, angle), optionally as a ramp of ``rise_s``.
* :class:`DoubleLaneChange`: ISO 3888-1 double lane change driven by a pure-pursuit preview driver on the
  plant's bicycle-model position (Coulter 1992's pure pursuit: curvature 2 e / L_d^2 towards the path point
  ``L_d = speed * preview_s`` ahead, front wheel angle atan(wheelbase * curvature)). The path through the
  lane centres uses smooth cosine transitions over sections 2 and 4.
* :class:`LoadProfile`: steps and ramps of external torque per motor from ``(t, motor, torque[, ramp_s])``
  entries (positive opposes positive rotation).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from emulator.physics.parameters import STEERING_WHEEL_TO_MOTOR_RATIO, MechanicsParams


@dataclass(frozen=True)
class SteeringStep:
    """Steering-wheel angle 0 before ``t0_s``, ``angle_rad`` after it (linear over ``rise_s`` if > 0)."""

    t0_s: float = 0.0
    angle_rad: float = math.radians(45.0)
    rise_s: float = 0.0

    def steer(
        self, t_s: float, x_m: float = 0.0, y_m: float = 0.0, psi_rad: float = 0.0
    ) -> tuple[float, float]:
        """(steering-wheel angle rad, rate rad/s) at time t_s; the vehicle position is ignored."""
        if t_s < self.t0_s:
            return 0.0, 0.0
        if self.rise_s > 0.0 and t_s < self.t0_s + self.rise_s:
            rate = self.angle_rad / self.rise_s
            return rate * (t_s - self.t0_s), rate
        return self.angle_rad, 0.0

    def reset(self) -> None:
        """Stateless; present for symmetry with :class:`DoubleLaneChange`."""


@dataclass(frozen=True)
class Iso3888Track:
    """ISO 3888-1 double lane change: section lengths (m) and the lane-centre offset (m)."""

    entry_m: float = 15.0  #: section 1
    change_m: float = 30.0  #: section 2 (lane change)
    side_m: float = 25.0  #: section 3 (side lane)
    back_m: float = 25.0  #: section 4 (change back)
    exit_m: float = 30.0  #: sections 5 and 6
    offset_m: float = 3.5  #: lateral offset of the side lane

    def centre_y(self, x_m: float) -> float:
        """Lateral position of the reference path at distance x_m from the track entry."""
        x1 = self.entry_m
        x2 = x1 + self.change_m
        x3 = x2 + self.side_m
        x4 = x3 + self.back_m
        if x_m <= x1 or x_m >= x4:
            return 0.0
        if x_m < x2:
            return self.offset_m * 0.5 * (1.0 - math.cos(math.pi * (x_m - x1) / self.change_m))
        if x_m <= x3:
            return self.offset_m
        return self.offset_m * 0.5 * (1.0 + math.cos(math.pi * (x_m - x3) / self.back_m))

    @property
    def length_m(self) -> float:
        return self.entry_m + self.change_m + self.side_m + self.back_m + self.exit_m

    def lane_half_widths_m(self, vehicle_width_m: float) -> tuple[float, float, float]:
        """Half widths of the entry, side and exit lanes (1.1 b + 0.25, 1.2 b + 0.25, 1.3 b + 0.25)."""
        return tuple(0.5 * (k * vehicle_width_m + 0.25) for k in (1.1, 1.2, 1.3))


class DoubleLaneChange:
    """Pure-pursuit preview driver through the ISO 3888-1 track.

    ``steer(t, x, y, psi)`` returns the steering-wheel angle and its rate (finite difference from the
    previous call). The driver's wheel angle is limited to ``max_wheel_rad``; the steering-wheel angle is
    the wheel angle times the overall steering ratio ``steering_ratio`` (16 by default: 256 motor per
    wheel / 16 motor per steering wheel).
    """

    def __init__(
        self,
        track: Iso3888Track | None = None,
        *,
        speed_mps: float = 60.0 / 3.6,
        preview_s: float = 0.6,
        wheelbase_m: float = 2.6,
        steering_ratio: float = MechanicsParams().motor_per_wheel_ratio / STEERING_WHEEL_TO_MOTOR_RATIO,
        max_wheel_rad: float = math.radians(10.0),
    ):
        if not (speed_mps > 0 and preview_s > 0 and wheelbase_m > 0 and steering_ratio > 0):
            raise ValueError("speed_mps, preview_s, wheelbase_m and steering_ratio must be positive")
        self.track = track or Iso3888Track()
        self.lookahead_m = speed_mps * preview_s
        self.wheelbase_m = wheelbase_m
        self.steering_ratio = steering_ratio
        self.max_wheel_rad = max_wheel_rad
        self._last: tuple[float, float] | None = None

    def reset(self) -> None:
        self._last = None

    def wheel_angle(self, x_m: float, y_m: float, psi_rad: float) -> float:
        """Front wheel angle the driver asks for, rad."""
        ld = self.lookahead_m
        # path point ld ahead along x; lateral error of that point in the vehicle frame
        tx = x_m + ld * math.cos(psi_rad)
        dx = tx - x_m
        dy = self.track.centre_y(tx) - y_m
        lateral = -math.sin(psi_rad) * dx + math.cos(psi_rad) * dy
        dist2 = dx * dx + dy * dy
        curvature = 2.0 * lateral / dist2
        angle = math.atan(self.wheelbase_m * curvature)
        return max(-self.max_wheel_rad, min(self.max_wheel_rad, angle))

    def steer(self, t_s: float, x_m: float, y_m: float, psi_rad: float) -> tuple[float, float]:
        angle = self.steering_ratio * self.wheel_angle(x_m, y_m, psi_rad)
        rate = 0.0
        if self._last is not None and t_s > self._last[0]:
            rate = (angle - self._last[1]) / (t_s - self._last[0])
        self._last = (t_s, angle)
        return angle, rate


@dataclass(frozen=True)
class LoadEntry:
    """From ``t_s`` on, motor(s) ``motors`` go to ``torque_nm`` (linearly over ``ramp_s`` if > 0)."""

    t_s: float
    motors: tuple[int, ...]
    torque_nm: float
    ramp_s: float = 0.0


class LoadProfile:
    """External load torque per motor as a sequence of steps and ramps."""

    def __init__(self, entries: Sequence[LoadEntry] = ()):
        self.entries = tuple(sorted(entries, key=lambda e: e.t_s))
        #: the entries' times, and per motor the segment (start, target, t0, ramp) in force once the first n
        #: entries have begun (index n): `torque` finds n by bisection instead of walking the entries (it
        #: runs twice per io period); the same segments, built by the same `_segment` calls
        self._times = [entry.t_s for entry in self.entries]
        self._segments: dict[int, list[tuple[float, float, float, float]]] = {}
        for motor in (1, 2):
            segment = (0.0, 0.0, -math.inf, 0.0)
            segments = [segment]
            for entry in self.entries:
                if motor in entry.motors:
                    segment = (_segment(*segment, entry.t_s), entry.torque_nm, entry.t_s, entry.ramp_s)
                segments.append(segment)
            self._segments[motor] = segments

    @classmethod
    def from_entries(cls, entries: Iterable[Any]) -> LoadProfile:
        """Entries as ``(t, motor, torque)`` / ``(t, motor, torque, ramp_s)`` tuples or dicts with keys
        ``t``, ``motor`` (1, 2 or "both"), ``torque`` and optionally ``ramp_s``."""
        built = []
        for k, entry in enumerate(entries):
            if isinstance(entry, Mapping):
                unknown = set(entry) - {"t", "motor", "torque", "ramp_s"}
                if unknown:
                    raise ValueError(
                        f"load entry {k}: unknown key {sorted(unknown)[0]!r}; allowed: "
                        "t, motor, torque, ramp_s"
                    )
                try:
                    t, motor, torque = entry["t"], entry["motor"], entry["torque"]
                except KeyError as missing:
                    raise ValueError(f"load entry {k}: missing key {missing.args[0]!r}") from None
                ramp = entry.get("ramp_s", 0.0)
            else:
                if len(entry) not in (3, 4):
                    raise ValueError(f"load entry {k}: expected (t, motor, torque[, ramp_s]), got {entry!r}")
                t, motor, torque = entry[:3]
                ramp = entry[3] if len(entry) == 4 else 0.0
            if motor in ("both", "all"):
                motors = (1, 2)
            elif motor in (1, 2, "1", "2"):
                motors = (int(motor),)
            else:
                raise ValueError(f"load entry {k}: motor must be 1, 2 or 'both', got {motor!r}")
            for name, value in (("t", t), ("torque", torque), ("ramp_s", ramp)):
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                    raise ValueError(f"load entry {k}: {name} must be a finite number, got {value!r}")
            if t < 0 or ramp < 0:
                raise ValueError(f"load entry {k}: t and ramp_s must be >= 0")
            built.append(LoadEntry(float(t), motors, float(torque), float(ramp)))
        return cls(built)

    @classmethod
    def paper(cls) -> LoadProfile:
        """The paper's profile: 10 N m on both motors at 0.1 s, 20 N m at 0.5 s."""
        return cls.from_entries([(0.1, "both", 10.0), (0.5, "both", 20.0)])

    def torque(self, motor: int, t_s: float) -> float:
        """External load torque on motor 1|2 at t_s, N m."""
        segments = self._segments.get(motor)
        if segments is None:  # no such motor: no entry loads it
            return 0.0
        start, target, t0, ramp = segments[bisect_right(self._times, t_s)]
        return _segment(start, target, t0, ramp, t_s)

    def torques(self, t_s: float) -> tuple[float, float]:
        return self.torque(1, t_s), self.torque(2, t_s)


def _segment(start: float, target: float, t0: float, ramp: float, t: float) -> float:
    if ramp <= 0.0 or t >= t0 + ramp:
        return target
    return start + (target - start) * (t - t0) / ramp
