"""Open-switch fault diagnosis of one inverter from the ECU's own sampled phase currents.

``OpenSwitchDetector.step(ia, ib, ic, theta_e, id_ref, iq_ref)`` runs once per tick and latches a
``FaultCode``. Two detectors run side by side; the first to confirm latches.

The expected dq current is the dq reference of ``reference_delay_ticks`` ticks ago (the current answers
the reference with the bus's one-tick computation delay) through a first-order lag of
``tracking_tau_ticks`` (default 1/(wc ts) with the common current bandwidth wc = 2 pi fs / 20 of
``controllers.design_targets``), rotated to phase currents by inverse Park with the *present* sampled angle.

1. Residual / stuck-phase detector (works at standstill, where a steering actuator holds position with DC
   phase currents). Phase x is "stuck" in a tick when
   - the measured current vector is established: |i_meas| >= ``min_current_a`` (amplitude-invariant
     Clarke), so a reference step whose current has not built up yet is ignored;
   - the expected phase current is a substantial part of the vector:
     |i_x,exp| >= ``min_current_a`` and >= ``expected_fraction`` * |i_exp|;
   - the measured phase current is near zero relative to the measured vector:
     |i_x,meas| <= ``zero_band_a`` + ``zero_fraction`` * |i_meas|.
   A healthy drive can only meet the last two together if the measured vector is off the expected one by
   more than acos(zero_fraction)-asin(expected_fraction) (about 18 deg with the defaults), which dq
   current control at steady state or after a magnitude step does not do. A stuck phase with a positive
   expected current means the *upper* switch (S1/S3/S5) is open (the phase cannot source current), with
   a negative one the *lower* switch (S2/S4/S6). The per-(phase, sign) counter counts up while stuck and
   down by ``counter_decay`` otherwise; ``confirm_ticks`` confirms.
2. Normalised average residual over whole electrical periods (works at speed, where a phase passes
   through zero every half period so a stuck phase is not continuously visible): the residual
   r_x = i_x,meas - i_x,exp is integrated over electrical angle (weight |d theta_e|) until at least one
   electrical revolution *and* ``min_window_ticks`` have passed, then divided by the angle-weighted mean
   of |i_exp|. A healthy drive gives about 0 (a dq tracking transient averages out over the window); an
   open upper switch of phase a removes the positive half-wave of ia, a mean residual of about -1/pi of the
   amplitude (negative -> upper switch, positive -> lower switch). A window that has not covered one
   revolution after ``max_window_ticks`` is dropped (so the method needs more than
   2 pi / (max_window_ticks ts) electrical rad/s: 15.7 rad/s at 1 kHz), and one whose mean expected
   magnitude is below ``min_current_a`` gives no verdict, and so does one that starts less than
   ``settle_ticks`` after the dq reference last moved by more than ``max_reference_change`` of its
   magnitude (a tracking transient, not a fault signature, and the current loop of the bench is not the
   first-order model above);
   ``average_confirm_windows`` consecutive windows with the same verdict confirm.

After a switch fault is latched, the detector keeps watching: if the opposite switch of the same phase is
also confirmed, the code becomes "open phase" (both switches open); ``latched_tick`` stays the first one.
The thresholds are chosen, not measured on a bench: the tests check them on synthetic signals; the bench
issue measures detection time and false-alarm rate on the plant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

_TWO_PI = 2.0 * math.pi
_SQRT3_2 = 0.5 * math.sqrt(3.0)
_INV_SQRT3 = 1.0 / math.sqrt(3.0)


class FaultCode(IntEnum):
    """Detected fault (bus signal ``ECUx_Status.FaultCode``). S1/S2 upper/lower of phase a, S3/S4 of b,
    S5/S6 of c."""

    NONE = 0
    OPEN_S1 = 1
    OPEN_S2 = 2
    OPEN_S3 = 3
    OPEN_S4 = 4
    OPEN_S5 = 5
    OPEN_S6 = 6
    OPEN_PHASE_A = 7
    OPEN_PHASE_B = 8
    OPEN_PHASE_C = 9


def switch_code(phase: int, upper: bool) -> FaultCode:
    """Code of the open switch of ``phase`` (0 = a, 1 = b, 2 = c), upper or lower."""
    return FaultCode(1 + 2 * phase + (0 if upper else 1))


@dataclass(frozen=True)
class DetectorConfig:
    """Thresholds and windows (currents in A, angles in rad, speeds electrical rad/s)."""

    min_current_a: float = 2.0
    expected_fraction: float = 0.5
    zero_band_a: float = 0.3
    zero_fraction: float = 0.1
    confirm_ticks: int = 5
    counter_decay: int = 2
    reference_delay_ticks: int = 1
    tracking_tau_ticks: float = 20.0 / (2.0 * math.pi)
    max_reference_change: float = 0.2
    settle_ticks: int = 30
    min_window_ticks: int = 20
    max_window_ticks: int = 400
    average_threshold: float = 0.15
    average_confirm_windows: int = 1

    def __post_init__(self) -> None:
        if self.confirm_ticks < 1 or self.counter_decay < 0 or self.reference_delay_ticks < 0:
            raise ValueError("confirm_ticks >= 1, counter_decay >= 0, reference_delay_ticks >= 0")
        if not 0.0 < self.expected_fraction <= 1.0 or not 0.0 <= self.zero_fraction < 1.0:
            raise ValueError("expected_fraction in (0, 1], zero_fraction in [0, 1)")
        if self.min_window_ticks < 1 or self.max_window_ticks < self.min_window_ticks:
            raise ValueError("1 <= min_window_ticks <= max_window_ticks")
        if self.tracking_tau_ticks < 0.0 or self.max_reference_change <= 0.0:
            raise ValueError("tracking_tau_ticks >= 0 and max_reference_change > 0")
        if self.average_confirm_windows < 1:
            raise ValueError("average_confirm_windows must be >= 1")


class OpenSwitchDetector:
    """Per-tick open-switch detector (plain floats). ``code`` and ``latched_tick`` hold the verdict."""

    def __init__(self, config: DetectorConfig | None = None):
        self.config = config or DetectorConfig()
        self.reset()

    def reset(self) -> None:
        c = self.config
        self.tick = 0
        self.code = FaultCode.NONE
        self.latched_tick: int | None = None
        self.detected_by: str | None = None
        self._counters = [0] * 6  # index 2 * phase + (0 upper, 1 lower)
        self._confirmed = [False] * 6
        self._refs = [(0.0, 0.0)] * (c.reference_delay_ticks + 1)
        self._track = 1.0 / (1.0 + c.tracking_tau_ticks)  # backward-Euler first-order lag per tick
        self._id_exp = 0.0
        self._iq_exp = 0.0
        self._anchor = (0.0, 0.0)  # dq reference at its last significant change
        self._steady_since = 0  # tick of that change
        self._window_start = 0
        self._theta_prev: float | None = None
        self._window_ticks = 0
        self._window_angle = 0.0
        self._window_mag = 0.0
        self._window_res = [0.0, 0.0, 0.0]
        self._average_votes = [0] * 6

    def step(
        self, ia_a: float, ib_a: float, ic_a: float, theta_e_rad: float, id_ref_a: float, iq_ref_a: float
    ) -> FaultCode:
        """One tick with the sampled phase currents (A), the sampled electrical angle (rad) and this
        tick's dq current references (A, after coupling). Returns the (latched) fault code."""
        self._refs.append((id_ref_a, iq_ref_a))
        id_del, iq_del = self._refs.pop(0)
        self._id_exp += self._track * (id_del - self._id_exp)
        self._iq_exp += self._track * (iq_del - self._iq_exp)
        id_exp, iq_exp = self._id_exp, self._iq_exp
        cos_t = math.cos(theta_e_rad)
        sin_t = math.sin(theta_e_rad)
        # inverse Park (amplitude invariant) of the delayed reference
        alpha = id_exp * cos_t - iq_exp * sin_t
        beta = id_exp * sin_t + iq_exp * cos_t
        expected = (alpha, -0.5 * alpha + _SQRT3_2 * beta, -0.5 * alpha - _SQRT3_2 * beta)
        mag_exp = math.sqrt(alpha * alpha + beta * beta)
        measured = (ia_a, ib_a, ic_a)
        m_alpha = (2.0 * ia_a - ib_a - ic_a) / 3.0
        m_beta = (ib_a - ic_a) * _INV_SQRT3
        mag_meas = math.sqrt(m_alpha * m_alpha + m_beta * m_beta)
        if not (math.isfinite(mag_meas) and math.isfinite(mag_exp)):
            raise ValueError("detector inputs must be finite")

        self._stuck_phase_update(measured, expected, mag_meas, mag_exp)
        self._average_update(measured, expected, mag_exp, theta_e_rad, iq_del, id_del)
        self.tick += 1
        return self.code

    def _stuck_phase_update(self, measured, expected, mag_meas: float, mag_exp: float) -> None:
        c = self.config
        counters = self._counters
        decay = c.counter_decay
        if mag_meas < c.min_current_a:  # current not established: nothing can be stuck
            for k in range(6):
                counters[k] = counters[k] - decay if counters[k] > decay else 0
            return
        zero_limit = c.zero_band_a + c.zero_fraction * mag_meas
        exp_limit = c.expected_fraction * mag_exp
        if exp_limit < c.min_current_a:
            exp_limit = c.min_current_a
        for phase in range(3):
            i_exp = expected[phase]
            near_zero = -zero_limit <= measured[phase] <= zero_limit
            k = 2 * phase
            for kk, stuck, upper in (
                (k, near_zero and i_exp >= exp_limit, True),
                (k + 1, near_zero and i_exp <= -exp_limit, False),
            ):
                if stuck:
                    counters[kk] += 1
                    if counters[kk] >= c.confirm_ticks:
                        self._confirm(phase, upper, "stuck-phase")
                else:
                    counters[kk] = counters[kk] - decay if counters[kk] > decay else 0

    def _average_update(
        self, measured, expected, mag_exp: float, theta_e: float, iq_ref: float, id_ref: float
    ) -> None:
        c = self.config
        ad, aq = self._anchor
        allowed = c.max_reference_change * max(math.sqrt(ad * ad + aq * aq), c.min_current_a)
        if abs(id_ref - ad) > allowed or abs(iq_ref - aq) > allowed:
            self._anchor = (id_ref, iq_ref)
            self._steady_since = self.tick
        previous = self._theta_prev
        self._theta_prev = theta_e
        if previous is None:
            return
        speed = abs((theta_e - previous + math.pi) % _TWO_PI - math.pi)  # electrical rad this tick
        self._window_ticks += 1
        self._window_angle += speed
        self._window_mag += mag_exp * speed
        res = self._window_res
        res[0] += (measured[0] - expected[0]) * speed
        res[1] += (measured[1] - expected[1]) * speed
        res[2] += (measured[2] - expected[2]) * speed
        if self._window_angle < _TWO_PI or self._window_ticks < c.min_window_ticks:
            if self._window_ticks >= c.max_window_ticks:  # too slow for this method: start over
                self._clear_window()
            return
        mean_mag = self._window_mag / self._window_angle
        steady = self._steady_since <= self._window_start - c.settle_ticks
        usable = mean_mag >= c.min_current_a and steady
        verdict = None
        if usable:
            normalised = [r / self._window_mag for r in res]
            worst = max(range(3), key=lambda p: abs(normalised[p]))
            if abs(normalised[worst]) >= c.average_threshold:
                verdict = (worst, normalised[worst] < 0.0)
        self._clear_window()
        for k in range(6):
            if verdict is not None and k == 2 * verdict[0] + (0 if verdict[1] else 1):
                self._average_votes[k] += 1
                if self._average_votes[k] >= c.average_confirm_windows:
                    self._confirm(verdict[0], verdict[1], "average-residual")
            else:
                self._average_votes[k] = 0

    def _clear_window(self) -> None:
        self._window_ticks = 0
        self._window_angle = 0.0
        self._window_mag = 0.0
        self._window_res = [0.0, 0.0, 0.0]
        self._window_start = self.tick

    def _confirm(self, phase: int, upper: bool, method: str) -> None:
        k = 2 * phase + (0 if upper else 1)
        self._confirmed[k] = True
        if self.code == FaultCode.NONE:
            self.code = switch_code(phase, upper)
            self.latched_tick = self.tick
            self.detected_by = method
        elif self._confirmed[2 * phase] and self._confirmed[2 * phase + 1]:
            self.code = FaultCode(FaultCode.OPEN_PHASE_A + phase)
