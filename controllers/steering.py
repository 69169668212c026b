"""Supervisor laws: steering-wheel angle -> motor angle reference, the motor-angle loop that produces the
total q-current demand, and the split of that demand between the two motors per mode.

Chosen where the paper is vague (it gives only the 45 deg -> 720 deg step):

* Ratio: motor angle = 16 x steering-wheel angle (45 deg -> 720 deg), same sign and zero.
* Reference shaping (``ReferenceShaper``): an optional rate limit (rad/s at the motor) followed by an
  optional first-order prefilter; it also returns the reference rate used as speed feed-forward. A raw
  720 deg step would only saturate the current limit and wind up the loop.
* Angle loop (``AngleController``): cascaded P position -> PI speed, output = total q current
  I = iq1 + iq2 (A), so the torque on the shaft is Kt I with Kt = 1.5 p psi_f of one motor (both motors
  carry half of I in dual mode). ``design`` places the speed-loop crossover at the requested bandwidth
  (Kp_w = J wc / Kt), the PI zero a factor ``integral_ratio`` (4) below it and the position crossover a
  factor ``position_ratio`` (4) below it: the usual cascade separation, leaving the speed loop's phase
  for the position loop. The speed bandwidth must stay well below the current-loop bandwidth (the
  current loop and the bus add about 2-3 ticks of delay): about 1/3 of it is the practical ceiling.
* Anti-windup: the current demand is clamped to +-``current_limit_a``; the speed integrator is frozen
  while the clamp is active in the direction of the speed error (conditional integration).
* Speed: measured (``omega_meas_rad_s``) if given, otherwise a backward difference of the measured angle
  through a first-order filter with ``speed_filter_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

from controllers.load_transfer import LoadTransfer


class Mode(IntEnum):
    """Operating mode (trace column ``mode``, bus signal ``SUP_MotorCmd.Mode``)."""

    DUAL = 0
    SINGLE_ECU1 = 1
    SINGLE_ECU2 = 2
    SAFE_STOP = 3


def steering_to_motor_angle(steer_angle_rad: float, ratio: float) -> float:
    """Motor angle reference (rad) for a steering-wheel angle (rad); ``ratio`` is the scenario's
    `[steering] ratio` (16 on this bench: 45 deg at the steering wheel = 720 deg at the motor)."""
    return ratio * steer_angle_rad


@dataclass(frozen=True)
class ReferenceShaperConfig:
    """``max_rate_rad_s``: motor-side rate limit (None = none); ``prefilter_s``: first-order time constant
    (0 = none); ``tick_s``: tick (s)."""

    tick_s: float = 1e-3
    max_rate_rad_s: float | None = None
    prefilter_s: float = 0.0

    def __post_init__(self) -> None:
        if not self.tick_s > 0.0:
            raise ValueError("tick_s must be > 0")
        if self.max_rate_rad_s is not None and not self.max_rate_rad_s > 0.0:
            raise ValueError("max_rate_rad_s must be > 0 or None")
        if self.prefilter_s < 0.0:
            raise ValueError("prefilter_s must be >= 0")


class ReferenceShaper:
    """Rate limit + first-order prefilter of the motor angle reference; ``step`` -> (ref rad, rate rad/s)."""

    def __init__(self, config: ReferenceShaperConfig | None = None):
        self.config = config or ReferenceShaperConfig()
        c = self.config
        self._alpha = c.tick_s / (c.prefilter_s + c.tick_s) if c.prefilter_s > 0.0 else 1.0
        self._max_step = c.max_rate_rad_s * c.tick_s if c.max_rate_rad_s is not None else math.inf
        self.reset()

    def reset(self, angle_rad: float = 0.0) -> None:
        self._limited = angle_rad
        self._filtered = angle_rad

    def step(self, target_rad: float) -> tuple[float, float]:
        if not math.isfinite(target_rad):
            raise ValueError(f"reference must be finite, got {target_rad!r}")
        delta = target_rad - self._limited
        m = self._max_step
        self._limited += m if delta > m else -m if delta < -m else delta
        previous = self._filtered
        self._filtered += self._alpha * (self._limited - self._filtered)
        return self._filtered, (self._filtered - previous) / self.config.tick_s


@dataclass(frozen=True)
class AngleControllerGains:
    """Gains of the cascade: ``kp_pos_per_s`` (rad/s per rad), ``kp_speed_a_s_per_rad`` (A per rad/s),
    ``ki_speed_a_per_rad`` (A per rad of integrated speed error), limits and filter."""

    tick_s: float
    kp_pos_per_s: float
    kp_speed_a_s_per_rad: float
    ki_speed_a_per_rad: float
    current_limit_a: float
    speed_limit_rad_s: float | None = None
    speed_filter_s: float = 2e-3
    rate_feedforward: float = 1.0


def design(
    j_total_kgm2: float,
    kt_nm_per_a: float,
    tick_s: float,
    speed_bandwidth_hz: float,
    current_limit_a: float,
    *,
    integral_ratio: float = 4.0,
    position_ratio: float = 4.0,
    speed_limit_rad_s: float | None = None,
    speed_filter_s: float | None = None,
) -> AngleControllerGains:
    """Gains of the angle cascade from plain numbers.

    ``j_total_kgm2``: inertia reflected to one motor shaft (both rotors + gears + rack + wheels);
    ``kt_nm_per_a``: torque constant of one motor (1.5 p psi_f), the loop's output being the *total*
    current of both motors; ``tick_s``: supervisor tick; ``speed_bandwidth_hz``: speed-loop crossover;
    ``current_limit_a``: limit of the total demand. ``speed_filter_s`` None = 1/(10 wc).
    """
    for name, value in (
        ("j_total_kgm2", j_total_kgm2),
        ("kt_nm_per_a", kt_nm_per_a),
        ("tick_s", tick_s),
        ("speed_bandwidth_hz", speed_bandwidth_hz),
        ("current_limit_a", current_limit_a),
    ):
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    wc = 2.0 * math.pi * speed_bandwidth_hz
    if wc * tick_s > 0.3:
        raise ValueError(f"speed bandwidth {speed_bandwidth_hz} Hz too high for ts={tick_s} s (wc*ts > 0.3)")
    kp_speed = j_total_kgm2 * wc / kt_nm_per_a
    return AngleControllerGains(
        tick_s=tick_s,
        kp_pos_per_s=wc / position_ratio,
        kp_speed_a_s_per_rad=kp_speed,
        ki_speed_a_per_rad=kp_speed * wc / integral_ratio,
        current_limit_a=current_limit_a,
        speed_limit_rad_s=speed_limit_rad_s,
        speed_filter_s=speed_filter_s if speed_filter_s is not None else 1.0 / (10.0 * wc),
    )


class AngleController:
    """Motor-angle loop: ``step(ref, meas, ...)`` -> total q-current demand I = iq1 + iq2 (A)."""

    def __init__(self, gains: AngleControllerGains):
        self.gains = gains
        g = gains
        self._filter = g.speed_filter_s / (g.speed_filter_s + g.tick_s)
        self.reset()

    def reset(self, angle_rad: float | None = None) -> None:
        self._integral_a = 0.0
        self._theta_prev = angle_rad
        self._omega_est = 0.0
        self.demand_a = 0.0

    def step(
        self,
        angle_ref_rad: float,
        angle_meas_rad: float,
        omega_meas_rad_s: float | None = None,
        ref_rate_rad_s: float = 0.0,
    ) -> float:
        g = self.gains
        if not (math.isfinite(angle_ref_rad) and math.isfinite(angle_meas_rad)):
            raise ValueError("angle inputs must be finite")
        if omega_meas_rad_s is None:
            if self._theta_prev is not None:
                raw = (angle_meas_rad - self._theta_prev) / g.tick_s
                self._omega_est = self._filter * self._omega_est + (1.0 - self._filter) * raw
            self._theta_prev = angle_meas_rad
            omega = self._omega_est
        else:
            omega = omega_meas_rad_s
        speed_ref = g.kp_pos_per_s * (angle_ref_rad - angle_meas_rad) + g.rate_feedforward * ref_rate_rad_s
        lim_w = g.speed_limit_rad_s
        if lim_w is not None:
            speed_ref = lim_w if speed_ref > lim_w else -lim_w if speed_ref < -lim_w else speed_ref
        e_w = speed_ref - omega
        p_term = g.kp_speed_a_s_per_rad * e_w
        limit = g.current_limit_a
        unclamped = p_term + self._integral_a
        if not ((unclamped >= limit and e_w > 0.0) or (unclamped <= -limit and e_w < 0.0)):
            self._integral_a += g.ki_speed_a_per_rad * e_w * g.tick_s
            self._integral_a = (
                limit
                if self._integral_a > limit
                else (-limit if self._integral_a < -limit else self._integral_a)
            )
        demand = p_term + self._integral_a
        self.demand_a = limit if demand > limit else -limit if demand < -limit else demand
        return self.demand_a


def split_demand(total_a: float, mode: Mode, faulty_share: float = 0.0) -> tuple[float, float]:
    """(iq1, iq2) demand (A) from the total: dual 50/50; single-ECUx: motor x healthy, the other (faulty)
    motor gets ``faulty_share`` of the total (the load-transfer share, 0 once the transfer is done);
    safe stop: (0, 0)."""
    if mode == Mode.DUAL:
        half = 0.5 * total_a
        return half, half
    if mode == Mode.SINGLE_ECU1:
        faulty = faulty_share * total_a
        return total_a - faulty, faulty
    if mode == Mode.SINGLE_ECU2:
        faulty = faulty_share * total_a
        return faulty, total_a - faulty
    if mode == Mode.SAFE_STOP:
        return 0.0, 0.0
    raise ValueError(f"unknown mode {mode!r}")


class DemandSplitter:
    """The supervisor's per-tick split with the logarithmic handover.

    ``set_mode(mode, t_s)``: entering single-ECUx from dual starts a ``LoadTransfer`` at ``t_s`` (the
    faulty motor's share goes 0.5 -> 0 along eq. 10 over ``transfer_s`` in ``n_steps``); any other change
    applies at once. ``split(total_a, t_s)`` -> (iq1, iq2, load-transfer step).
    """

    def __init__(self, transfer_s: float = 0.05, n_steps: int = 11):
        self.transfer_s = transfer_s
        self.n_steps = n_steps
        self.mode = Mode.DUAL
        self.transfer: LoadTransfer | None = None

    def reset(self) -> None:
        self.mode = Mode.DUAL
        self.transfer = None

    def set_mode(self, mode: Mode, t_s: float, transfer: bool = True) -> None:
        """`transfer=False`: the change applies at once (a lost ECU has no load left to hand over)."""
        mode = Mode(mode)
        if mode == self.mode:
            return
        if transfer and self.mode == Mode.DUAL and mode in (Mode.SINGLE_ECU1, Mode.SINGLE_ECU2):
            self.transfer = LoadTransfer(t_s, self.transfer_s, self.n_steps, 0.5)
        else:
            self.transfer = None
        self.mode = mode

    def split(self, total_a: float, t_s: float) -> tuple[float, float, int]:
        if self.transfer is None:
            step = self.n_steps if self.mode in (Mode.SINGLE_ECU1, Mode.SINGLE_ECU2) else 0
            iq1, iq2 = split_demand(total_a, self.mode, 0.0)
            return iq1, iq2, step
        step, faulty, _ = self.transfer.at(t_s)
        iq1, iq2 = split_demand(total_a, self.mode, faulty)
        return iq1, iq2, step
