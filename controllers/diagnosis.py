"""Open-switch fault diagnosis of one inverter from the ECU's own current samples and voltage commands.

``OpenSwitchDetector(motor, sample_period_s).step(...)`` runs on every current sample and latches a
``FaultCode`` (the DBC's ``ECUx_Status.FaultCode`` table). It knows only the nominal motor (R, L, psi_f)
and what the ECU itself commanded; every threshold is a current (A), a time (s) or a ratio, never a
number of samples, so the same configuration serves a 1 kHz and a 20 kHz current loop.

Why not the reference: a high-gain current law accommodates an open switch. After an open S3 under
SADE-STSMC the angle loop parks the rotor where the current the motor can still make lies almost on the
q axis; the phase-b current the *reference* asks for is then small and a reference-based detector never
accumulates evidence. The law's *voltage command* still asks for the current the open switch blocks:
that is what this detector compares with the measurement.

1. Model residual (every sample, moving or standing still). A current observer runs the nominal
   isotropic model ``L di/dt = v - R i - j w psi_f e^(j theta)`` (alpha-beta, L = (Ld + Lq)/2) exactly
   over one sample period from its corrected estimate, driven by the voltage the ECU commanded
   ``computation_delay_samples`` samples before the interval (the duty computed at sample k-1 acts
   during the interval from sample k to k+1), with that interval's back-EMF rotating at the measured
   speed. The prediction is then corrected toward the measurement with a gain ``1 - exp(-Ts /
   observer_correction_s)`` (a continuous-time correction time constant, so the residual has about the
   same size at any sample rate). Phase x is *blocked* in a sample when
   - the residual ``r = i_meas - i_pred`` lies on phase x's axis (``|r - r_x u_x| <= zero_band_a +
     off_axis_fraction |r|``): one floating leg changes only its own leg voltage, so the current it
     takes away is along its own axis, and the other two phases carry what the model says;
   - the predicted phase current is a substantial part of the predicted vector:
     ``|i_x,pred| >= max(min_current_a + i_err, predicted_fraction |i_pred|)``, where ``i_err`` is
     the current the inverter's unmodelled voltage error (``inverter_voltage_error_v``: dead time) can
     make through the observer (below it a dead-time zone looks like a floating phase),
   - and the measured phase current stays near zero:
     ``|i_x,meas| <= zero_band_a + zero_fraction |i_meas|`` (the phase *floats*);
   or, the *clamped* form of the same fault, the residual lies on phase x's axis and the phase carries
   at least that limit less than predicted, ``-r_x >= max(min_current_a + i_err, predicted_fraction
   |i_pred|)`` for the upper switch (``+r_x`` for the lower), while its measured current does not flow
   the other way (``i_x,meas >= -(zero_band_a + zero_fraction |i_meas|)``). An open upper switch does
   not always float its phase: when the back-EMF and the other two legs drive positive current into
   the phase, the lower switch's diode carries it and the leg sits on the negative rail instead of at
   ``d_x vdc`` (the lower switch the same with the upper diode and the positive rail). The phase then
   carries current, but less than the model, which assumes the commanded leg voltage, predicts. This is
   what a load step against a holding drive does: the rack back-drives the rotor (in the bench's hold
   condition the 20 N m step at 0.5 s turns it at up to -300 rad/s electrical), and the
   floating-only test, blind while the diode conducted (6-25 A measured against 59-75 A predicted in
   phase a, PI, S1, seed 2, 20 kHz), first confirmed the fault 55 ms later when the position loop
   turned the rotor back across a floating interval; the clamped form confirms it in 4-5 ms.
   A healthy drive meets either form only with a model error of about half the current vector
   pointing along one phase axis;
   parameter errors (the +-3 % spread, a 0.75 mismatch of R and L) scale the residual with the current
   itself, so a phase near zero is predicted near zero too. Blocked with a positive predicted current
   means the *upper* switch (S1/S3/S5) cannot source it, with a negative one the *lower* (S2/S4/S6).
   Evidence per (phase, sign) grows by the sample period while blocked and shrinks by ``decay_ratio``
   times it otherwise; ``confirm_s`` of evidence confirms.
2. Normalised average of the model residual over the last electrical revolution (while moving; a
   sliding window of the samples that cover 2 pi of electrical angle turned in one direction, at most
   ``average_max_window_s`` long). Residuals of parameter errors and dead time rotate with the current
   and average out over a revolution; a missing half-wave does not. ``eps_x = sum(r_x |dtheta|) /
   sum(|i_pred| |dtheta|)``; the phase with the largest ``|eps|`` is the suspect if ``|eps| >=
   average_threshold`` (negative: upper switch) and the window's mean predicted current is at least
   ``average_min_current_a`` and the mean residual exceeds ``i_err``; the verdict must hold for
   ``average_confirm_s``.

Isolation: the first confirmed switch latches ``open_Sx`` (``latched_tick`` and ``latched_time_s``
stay that first report). The detector keeps watching: both switches of one phase confirmed is
``open_phase_x``; switches of two or more phases confirmed is ``open_multiple``.

3. Leg test (open switch or open phase?). One blocked sign cannot tell an open switch from an open leg:
   at a standstill the law asks the phase for one sign only, the law's integrator winds up along the
   blocked phase axis with that sign, and the supervisor switches the faulty drive off before the motion
   asks for the other. So after the first confirmed switch ``leg_test_pending`` is True, and once the
   ECU has handed its load over (q demand 0) it calls ``start_leg_test()`` (True the first time: the
   ECU then resets its current law, so no wound-up integrator holds the old sign) and keeps its gates
   on while the test runs: for ``test_s`` (or until the phase's other switch is confirmed)
   ``id_reference_a(theta_e)`` asks for a torque-free d-axis current of ``test_current_a`` with the sign
   that makes the suspect phase's share ``test_current_a |cos(theta_e - phi_x)|`` take the *other*
   sign. A working complementary switch carries that current; an open leg keeps the phase at zero while
   the model predicts it, which method 1 confirms (for the tested switch the share of the predicted
   vector is not required: the test itself puts the current there). Where the d axis is nearly
   perpendicular to the phase (share below ``min_current_a``), the test cannot tell and
   the single switch stands. A d-axis current makes no torque here: iq is 0 once the handover is done,
   so the reluctance torque (Ld - Lq) id iq is 0 too. (Open-circuit diagnosis from currents and from
   voltages is reviewed in B. Lu and S. K. Sharma, "A literature review of IGBT fault diagnostic and
   protection methods for power inverters", IEEE Trans. Ind. Appl. 45(5), 2009; the test current is
   this project's answer to the standstill case that current-signature methods leave open.) It costs
   ``test_current_a`` of d current for at most ``test_s`` in a drive that is already faulty, and nothing
   in a healthy one (the test starts only after a confirmed switch, so a healthy run's trace is
   unchanged).

Samples taken while the gates are off, or whose interval followed a gate-off or a held (stale) sample,
only restart the observer.
"""

from __future__ import annotations

import cmath
import math
from collections import deque
from dataclasses import dataclass
from enum import IntEnum

from controllers.current_loops.plant_model import MotorNominal

_TWO_PI = 2.0 * math.pi
_SQRT3_2 = 0.5 * math.sqrt(3.0)
_INV_SQRT3 = 1.0 / math.sqrt(3.0)
_AXES = tuple(cmath.exp(2j * math.pi * x / 3.0) for x in range(3))  # phase a, b, c axes in alpha-beta
_AXES_CONJUGATE = tuple(axis.conjugate() for axis in _AXES)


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
    OPEN_MULTIPLE = 10


def switch_code(phase: int, upper: bool) -> FaultCode:
    """Code of the open switch of ``phase`` (0 = a, 1 = b, 2 = c), upper or lower."""
    return FaultCode(1 + 2 * phase + (0 if upper else 1))


def code_of_open_switches(switches: set[int]) -> FaultCode:
    """The code that names a set of open switches (0 = S1 .. 5 = S6): one switch, one phase, or several."""
    if not switches:
        return FaultCode.NONE
    phases = {s // 2 for s in switches}
    if len(phases) > 1:
        return FaultCode.OPEN_MULTIPLE
    if len(switches) == 2:
        return FaultCode(FaultCode.OPEN_PHASE_A + phases.pop())
    (only,) = switches
    return switch_code(only // 2, only % 2 == 0)


@dataclass(frozen=True)
class DetectorConfig:
    """Thresholds in physical units: currents A, times s, ratios 1. No sample counts."""

    computation_delay_samples: int = 1  #: the duty computed at sample k acts from sample k + this on
    observer_correction_s: float = 0.4e-3  #: time constant of the observer's pull to the measurement, s
    min_current_a: float = 3.0  #: smallest predicted phase current that counts as blocked, A
    predicted_fraction: float = 0.5  #: and the part of the predicted vector it must be
    zero_band_a: float = 0.5  #: "near zero" for a measured phase current: this (5 x 0.1 A noise) ...
    zero_fraction: float = 0.1  #: ... plus this fraction of the measured vector
    off_axis_fraction: float = 0.3  #: residual off the phase's axis: at most zero_band_a + this of it
    confirm_s: float = 3e-3  #: evidence that confirms a blocked phase, s
    decay_ratio: float = 0.5  #: evidence lost per second of not-blocked, s/s
    average_threshold: float = 0.35  #: |normalised average residual| that names a phase
    average_min_current_a: float = 1.0  #: smallest mean predicted current of a window with a verdict, A
    average_confirm_s: float = 2e-3  #: time the same average verdict must hold, s
    average_max_window_s: float = 0.1  #: longest window (slower turning: no average verdict), s
    #: largest phase-voltage error of the inverter that the model leaves out (dead time: 4/3 vdc t_dead
    #: f_pwm), V; the current it can make is added to ``min_current_a`` (0 for an ideal inverter)
    inverter_voltage_error_v: float = 0.0
    #: d-axis leg-test current after the handover (open switch or open leg?), A; 0 = no test
    test_current_a: float = 0.0
    test_s: float = 20e-3  #: length of the leg test after the handover, s

    def __post_init__(self) -> None:
        if self.computation_delay_samples < 0:
            raise ValueError("computation_delay_samples must be >= 0")
        positive = (
            "observer_correction_s",
            "min_current_a",
            "confirm_s",
            "average_min_current_a",
            "average_threshold",
            "average_confirm_s",
            "average_max_window_s",
        )
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        fractions = (self.zero_fraction, self.off_axis_fraction)
        if not 0.0 < self.predicted_fraction <= 1.0 or not all(0.0 <= f < 1.0 for f in fractions):
            raise ValueError("predicted_fraction in (0, 1], zero_fraction and off_axis_fraction in [0, 1)")
        non_negative = (
            "zero_band_a",
            "decay_ratio",
            "inverter_voltage_error_v",
            "test_current_a",
            "test_s",
        )
        for name in non_negative:
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be a number >= 0, got {value!r}")


def _phases(x: complex) -> tuple[float, float, float]:
    """Phase quantities (zero sequence 0) of an alpha-beta vector (amplitude invariant)."""
    half = 0.5 * x.real
    root = _SQRT3_2 * x.imag
    return x.real, -half + root, -half - root


class OpenSwitchDetector:
    """Per-sample open-switch detector of one inverter; see the module docstring.

    ``code``, ``latched_tick`` (sample index of the first report), ``latched_time_s`` and ``detected_by``
    hold the verdict.
    """

    def __init__(self, motor: MotorNominal, sample_period_s: float, config: DetectorConfig | None = None):
        if not (math.isfinite(sample_period_s) and sample_period_s > 0.0):
            raise ValueError(f"sample_period_s must be a positive number of seconds, got {sample_period_s!r}")
        self.motor = motor
        self.sample_period_s = float(sample_period_s)
        self.config = config or DetectorConfig()
        h = self.sample_period_s
        l_h = 0.5 * (motor.ld_h + motor.lq_h)
        self._r = motor.r_ohm
        self._psi_over_l = motor.psi_f_wb / l_h
        self._inv_tau = motor.r_ohm / l_h
        self._a = math.exp(-h * self._inv_tau)
        self._gain = 1.0 - math.exp(-h / self.config.observer_correction_s)
        # steady prediction error per volt of unmodelled voltage: (1 - a) / (1 - a (1 - g)) / R
        steady = (1.0 - self._a) / (1.0 - self._a * (1.0 - self._gain)) / self._r
        self._inverter_error_a = steady * self.config.inverter_voltage_error_v
        self._min_predicted_a = self.config.min_current_a + self._inverter_error_a
        #: longest averaging window in samples
        self._window_max_len = max(1, int(self.config.average_max_window_s / self.sample_period_s))
        self.reset()

    def reset(self) -> None:
        self.tick = 0
        self.code = FaultCode.NONE
        self.latched_tick: int | None = None
        self.latched_time_s: float | None = None
        self.detected_by: str | None = None
        self._confirmed: set[int] = set()  # switch index 0..5 = S1..S6
        self._evidence = [0.0] * 6
        #: (duties, gates on, vdc) commanded at each of the last samples; None = gates off or a held sample
        self._commands: deque[tuple[tuple[float, float, float], bool, float] | None] = deque(
            maxlen=self.config.computation_delay_samples + 1
        )
        self._estimate: complex | None = None  # corrected observer current at the previous sample
        self._theta_prev = 0.0
        self._omega_prev = 0.0
        self._window: deque[tuple[float, float, float, float, float]] = deque()
        self._window_sums = [0.0, 0.0, 0.0, 0.0, 0.0]  # angle, r_a, r_b, r_c, |i_pred| (all x |dtheta|)
        self._window_direction = 0.0
        self._average_suspect: int | None = None
        self._average_since = 0.0
        self._test_switch: int | None = None  # the switch the leg test asks to conduct
        self._test_left_s: float | None = None  # None: not started
        self.code_tick: int | None = None  #: sample index of the last change of ``code``
        self.residual = 0j  #: last innovation i_meas - i_pred (alpha-beta, A), for traces and tests
        self.predicted = 0j  #: last prediction (alpha-beta, A)

    # ------------------------------------------------------------------ the leg test
    @property
    def leg_test_pending(self) -> bool:
        """True from the first confirmed switch until the leg test is over (the ECU keeps its gates on)."""
        return self._test_switch is not None

    def start_leg_test(self) -> bool:
        """Start the leg test (the drive has no q demand now); True only on the call that starts it."""
        if self._test_switch is None or self._test_left_s is not None:
            return False
        self._test_left_s = self.config.test_s
        return True

    def id_reference_a(self, theta_e_rad: float) -> float:
        """The d-axis current (A) the FOC should follow at this sample: the running leg test's, else 0."""
        switch = self._test_switch
        if switch is None or self._test_left_s is None:
            return 0.0
        share = math.cos(theta_e_rad - _TWO_PI * (switch // 2) / 3.0)  # phase x current per A of id
        wanted = 1.0 if switch % 2 == 0 else -1.0  # upper switches carry positive phase current
        return math.copysign(self.config.test_current_a, wanted * share)

    def _test_tick(self) -> None:
        if self._test_switch in self._confirmed:
            self._test_switch = None
        elif self._test_left_s is not None:
            self._test_left_s -= self.sample_period_s
            if self._test_left_s <= 0.0:
                self._test_switch = None

    # ------------------------------------------------------------------ the sample
    def step(
        self,
        ia_a: float,
        ib_a: float,
        ic_a: float,
        theta_e_rad: float,
        omega_e_rad_s: float,
        vdc_v: float,
        duties: tuple[float, float, float],
        gates_on: bool,
        fresh: bool = True,
    ) -> FaultCode:
        """One current sample: the sampled phase currents (A), electrical angle (rad) and speed (rad/s),
        the DC link (V), the duties (0..1, legs a b c) the ECU commands at this sample and whether its
        gates are on; ``fresh`` False = a held (repeated) sample. Returns the latched fault code."""
        # one sum instead of nine checks (this runs per io sample): a NaN or an infinity makes it non-finite;
        # finite inputs (currents, angles, volts, duties: |x| < 1e6) cannot overflow it
        if not math.isfinite(
            ia_a + ib_a + ic_a + theta_e_rad + omega_e_rad_s + vdc_v + duties[0] + duties[1] + duties[2]
        ):
            raise ValueError("detector inputs must be finite")
        h = self.sample_period_s
        # the command that acted over the interval that ended at this sample
        applied = self._commands[0] if len(self._commands) == self._commands.maxlen else None
        self._commands.append((duties, gates_on, vdc_v) if (gates_on and fresh) else None)
        i_meas = complex((2.0 * ia_a - ib_a - ic_a) / 3.0, (ib_a - ic_a) * _INV_SQRT3)
        estimate = self._estimate
        if fresh and gates_on and applied is not None and estimate is not None:
            omega = 0.5 * (self._omega_prev + omega_e_rad_s)
            (da, db, dc), _, vdc_applied = applied
            v = vdc_applied * complex((2.0 * da - db - dc) / 3.0, (db - dc) * _INV_SQRT3)
            a = self._a
            emf = (
                1j
                * omega
                * self._psi_over_l
                * cmath.exp(1j * self._theta_prev)
                * (cmath.exp(1j * omega * h) - a)
                / complex(self._inv_tau, omega)
            )
            pred = a * estimate + (1.0 - a) * v / self._r - emf
            residual = i_meas - pred
            self.predicted, self.residual = pred, residual
            self._estimate = pred + self._gain * residual
            self._blocked_update(ia_a, ib_a, ic_a, i_meas, pred, residual)
            self._average_update(residual, pred, theta_e_rad)
        else:
            self._estimate = i_meas if (fresh and gates_on) else None
            self._clear_window()
        self._theta_prev = theta_e_rad
        self._omega_prev = omega_e_rad_s
        if self._test_switch is not None:
            self._test_tick()
        self.tick += 1
        return self.code

    # ------------------------------------------------------------------ method 1: blocked phase
    def _blocked_update(
        self, ia_a: float, ib_a: float, ic_a: float, i_meas: complex, pred: complex, residual: complex
    ) -> None:
        """Evidence of each switch: a phase measured near zero (floating) or carrying much less than
        predicted (clamped on the partner diode) while the model predicts a current through that phase's
        switch. The expensive parts (the off-axis test, the predicted phase currents, the limits) are
        computed only for a phase measured near zero (a few samples per zero crossing) or when the
        residual is at least the smallest blocked current (rare in a healthy drive): the same values and
        decisions as computing them always, at a fraction of the cost per sample."""
        c = self.config
        evidence = self._evidence
        zero_limit = c.zero_band_a + c.zero_fraction * abs(i_meas)
        decay = c.decay_ratio * self.sample_period_s
        predicted = None
        residual_a = abs(residual)
        # a clamped leg (the diode conducts) needs a residual of at least the smallest blocked current
        clamp_possible = residual_a >= self._min_predicted_a
        for phase, measured in ((0, ia_a), (1, ib_a), (2, ic_a)):
            near_zero = -zero_limit <= measured <= zero_limit
            if near_zero or clamp_possible:
                axis = _AXES[phase]
                along = (residual * _AXES_CONJUGATE[phase]).real  # the residual's phase-x current, A
                off_axis_limit = c.zero_band_a + c.off_axis_fraction * residual_a
                on_axis = abs(residual - along * axis) <= off_axis_limit
            else:
                on_axis = False
            if not on_axis:
                for switch in (2 * phase, 2 * phase + 1):
                    if evidence[switch] != 0.0:  # max(0.0, 0.0 - x) is 0.0 again: nothing to do
                        evidence[switch] = max(0.0, evidence[switch] - decay)
                continue
            if predicted is None:
                predicted = _phases(pred)
            p = predicted[phase]
            # the leg test puts the current on its phase itself: no share of the vector asked there
            tested = self._test_left_s is not None and self._test_switch in (2 * phase, 2 * phase + 1)
            limit = (
                self._min_predicted_a
                if tested
                else max(self._min_predicted_a, c.predicted_fraction * abs(pred))
            )
            # floating: the phase measured near zero while the model asks for current of one sign;
            # clamped: the phase conducts through the open switch's partner diode (its leg sits on the
            # other rail) and carries at least ``limit`` less than the model asks, along its own axis
            upper = (near_zero and p >= limit) or (measured >= -zero_limit and -along >= limit)
            lower = (near_zero and p <= -limit) or (measured <= zero_limit and along >= limit)
            for switch, blocked in ((2 * phase, upper), (2 * phase + 1, lower)):
                if blocked:
                    evidence[switch] += self.sample_period_s
                    if evidence[switch] >= c.confirm_s:
                        self._confirm(switch, "model-residual")
                else:
                    evidence[switch] = max(0.0, evidence[switch] - decay)

    # ------------------------------------------------------------------ method 2: average over a revolution
    def _average_update(self, residual: complex, pred: complex, theta_e: float) -> None:
        c = self.config
        step = (theta_e - self._theta_prev + math.pi) % _TWO_PI - math.pi  # electrical rad this sample
        if step == 0.0:
            self._average_verdict(None)
            return
        if step * self._window_direction < 0.0:  # turned back: a revolution in one direction starts anew
            self._clear_window()
        self._window_direction = step
        weight = abs(step)
        r_a, r_b, r_c = _phases(residual)
        entry = (weight, r_a * weight, r_b * weight, r_c * weight, abs(pred) * weight)
        sums = self._window_sums
        sums[0] += entry[0]
        sums[1] += entry[1]
        sums[2] += entry[2]
        sums[3] += entry[3]
        sums[4] += entry[4]
        window = self._window
        window.append(entry)
        max_len = self._window_max_len
        while len(window) > max_len or (len(window) > 1 and sums[0] - window[0][0] >= _TWO_PI):
            old = window.popleft()
            sums[0] -= old[0]
            sums[1] -= old[1]
            sums[2] -= old[2]
            sums[3] -= old[3]
            sums[4] -= old[4]
        if sums[0] < _TWO_PI or sums[4] < c.average_min_current_a * sums[0]:
            self._average_verdict(None)
            return
        eps = (sums[1] / sums[4], sums[2] / sums[4], sums[3] / sums[4])
        worst = 0  # the first phase of the largest |eps| (what max(range(3), key=...) gives)
        if abs(eps[1]) > abs(eps[worst]):
            worst = 1
        if abs(eps[2]) > abs(eps[worst]):
            worst = 2
        # the mean residual must be a part of the current and more than the inverter's error can make
        if abs(eps[worst]) < c.average_threshold or abs(sums[1 + worst]) < self._inverter_error_a * sums[0]:
            self._average_verdict(None)
            return
        self._average_verdict(2 * worst + (0 if eps[worst] < 0.0 else 1))

    def _average_verdict(self, switch: int | None) -> None:
        if switch is None or switch != self._average_suspect:
            self._average_suspect = switch
            self._average_since = 0.0
            return
        self._average_since += self.sample_period_s
        if self._average_since >= self.config.average_confirm_s:
            self._confirm(switch, "average-residual")

    def _clear_window(self) -> None:
        self._window.clear()
        self._window_sums = [0.0, 0.0, 0.0, 0.0, 0.0]
        self._window_direction = 0.0
        self._average_suspect = None
        self._average_since = 0.0

    # ------------------------------------------------------------------ isolation
    def _confirm(self, switch: int, method: str) -> None:
        if switch in self._confirmed:
            return
        self._confirmed.add(switch)
        self.code = code_of_open_switches(self._confirmed)
        self.code_tick = self.tick
        if self.latched_tick is None:
            self.latched_tick = self.tick
            self.latched_time_s = self.tick * self.sample_period_s
            self.detected_by = method
            if self.config.test_current_a > 0.0 and self.config.test_s > 0.0:
                self._test_switch = switch ^ 1  # the phase's other switch: does it conduct?
