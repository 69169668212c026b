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

import math
from dataclasses import dataclass
from enum import IntEnum
from types import ModuleType

from controllers import io_kernel
from controllers._jit import kernel_array
from controllers.current_loops.plant_model import MotorNominal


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
    return FaultCode(io_kernel.code_of_switches(sum(1 << s for s in switches)))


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


class OpenSwitchDetector:
    """Per-sample open-switch detector of one inverter; see the module docstring.

    ``code``, ``latched_tick`` (sample index of the first report), ``latched_time_s`` and ``detected_by``
    hold the verdict. The numerics are :func:`controllers.io_kernel.detector_step` on ``params``,
    ``state`` and ``window`` (kernel arrays this object owns; the ECU's compiled io sample runs the same
    kernel on them).
    """

    def __init__(
        self,
        motor: MotorNominal,
        sample_period_s: float,
        config: DetectorConfig | None = None,
        kernels: ModuleType = io_kernel,
    ):
        """``kernels``: the kernel module (default the compiled one; the tests pass the pure-Python
        reference, controllers._jit.reference_io_kernel())."""
        k = self._k = kernels
        if not (math.isfinite(sample_period_s) and sample_period_s > 0.0):
            raise ValueError(f"sample_period_s must be a positive number of seconds, got {sample_period_s!r}")
        self.motor = motor
        self.sample_period_s = float(sample_period_s)
        self.config = c = config or DetectorConfig()
        h = self.sample_period_s
        l_h = 0.5 * (motor.ld_h + motor.lq_h)
        inv_tau = motor.r_ohm / l_h
        a = math.exp(-h * inv_tau)
        gain = 1.0 - math.exp(-h / c.observer_correction_s)
        # steady prediction error per volt of unmodelled voltage: (1 - a) / (1 - a (1 - g)) / R
        steady = (1.0 - a) / (1.0 - a * (1.0 - gain)) / motor.r_ohm
        inverter_error_a = steady * c.inverter_voltage_error_v
        par = [0.0] * k.DETECTOR_PARAMS_LEN
        par[k.DP_ON] = 1.0
        par[k.DP_H] = h
        par[k.DP_R] = motor.r_ohm
        par[k.DP_PSI_OVER_L] = motor.psi_f_wb / l_h
        par[k.DP_INV_TAU] = inv_tau
        par[k.DP_A] = a
        par[k.DP_GAIN] = gain
        par[k.DP_INVERTER_ERROR_A] = inverter_error_a
        par[k.DP_MIN_PREDICTED_A] = c.min_current_a + inverter_error_a
        par[k.DP_WINDOW_MAX] = max(1, int(c.average_max_window_s / h))  # longest averaging window, samples
        par[k.DP_ZERO_BAND_A] = c.zero_band_a
        par[k.DP_ZERO_FRACTION] = c.zero_fraction
        par[k.DP_OFF_AXIS_FRACTION] = c.off_axis_fraction
        par[k.DP_CONFIRM_S] = c.confirm_s
        par[k.DP_DECAY_RATIO] = c.decay_ratio
        par[k.DP_AVERAGE_THRESHOLD] = c.average_threshold
        par[k.DP_AVERAGE_MIN_CURRENT_A] = c.average_min_current_a
        par[k.DP_AVERAGE_CONFIRM_S] = c.average_confirm_s
        par[k.DP_TEST_CURRENT_A] = c.test_current_a
        par[k.DP_TEST_S] = c.test_s
        par[k.DP_COMMANDS] = c.computation_delay_samples + 1
        par[k.DP_TEST_ON] = 1.0 if (c.test_current_a > 0.0 and c.test_s > 0.0) else 0.0
        par[k.DP_PREDICTED_FRACTION] = c.predicted_fraction
        self.params = kernel_array(k, par)
        self._initial_state = k.detector_initial_state(par)
        self.state = kernel_array(k, self._initial_state)
        self.window = kernel_array(k, [0.0] * k.window_len(par))
        self.reset()

    def reset(self) -> None:
        self.state[:] = self._initial_state  # in place: a bound io sample function sees it

    # ------------------------------------------------------------------ the verdict (read from the state)
    @property
    def tick(self) -> int:
        """Samples seen since the last reset."""
        return int(self.state[io_kernel.DS_TICK])

    @property
    def code(self) -> FaultCode:
        return FaultCode(int(self.state[io_kernel.DS_CODE]))

    @property
    def code_tick(self) -> int | None:
        """Sample index of the last change of ``code``."""
        return _index_or_none(self.state[io_kernel.DS_CODE_TICK])

    @property
    def latched_tick(self) -> int | None:
        return _index_or_none(self.state[io_kernel.DS_LATCHED_TICK])

    @property
    def latched_time_s(self) -> float | None:
        tick = self.latched_tick
        return None if tick is None else tick * self.sample_period_s

    @property
    def detected_by(self) -> str | None:
        return _METHODS.get(int(self.state[io_kernel.DS_DETECTED_BY]))

    @property
    def residual(self) -> complex:
        """Last innovation i_meas - i_pred (alpha-beta, A), for traces and tests."""
        return complex(float(self.state[io_kernel.DS_RESIDUAL]), float(self.state[io_kernel.DS_RESIDUAL + 1]))

    @property
    def predicted(self) -> complex:
        """Last prediction (alpha-beta, A)."""
        return complex(
            float(self.state[io_kernel.DS_PREDICTED]), float(self.state[io_kernel.DS_PREDICTED + 1])
        )

    # ------------------------------------------------------------------ the leg test
    @property
    def leg_test_pending(self) -> bool:
        """True from the first confirmed switch until the leg test is over (the ECU keeps its gates on)."""
        return self.state[io_kernel.DS_TEST_SWITCH] >= 0.0

    def start_leg_test(self) -> bool:
        """Start the leg test (the drive has no q demand now); True only on the call that starts it."""
        st = self.state
        if st[io_kernel.DS_TEST_SWITCH] < 0.0 or st[io_kernel.DS_TEST_STARTED] != 0.0:
            return False
        st[io_kernel.DS_TEST_STARTED] = 1.0
        st[io_kernel.DS_TEST_LEFT_S] = self.config.test_s
        return True

    def id_reference_a(self, theta_e_rad: float) -> float:
        """The d-axis current (A) the FOC should follow at this sample: the running leg test's, else 0."""
        return self._k.detector_id_reference(self.params, self.state, theta_e_rad)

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
        code = self._k.detector_step(
            self.params,
            self.state,
            self.window,
            ia_a,
            ib_a,
            ic_a,
            theta_e_rad,
            omega_e_rad_s,
            vdc_v,
            duties[0],
            duties[1],
            duties[2],
            bool(gates_on),
            bool(fresh),
        )
        if code < 0:
            raise ValueError("detector inputs must be finite")
        return FaultCode(code)


_METHODS = {
    int(io_kernel.METHOD_MODEL_RESIDUAL): "model-residual",
    int(io_kernel.METHOD_AVERAGE_RESIDUAL): "average-residual",
}


def _index_or_none(value: float) -> int | None:
    return None if value < 0.0 else int(value)
