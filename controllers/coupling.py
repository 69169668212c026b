"""Mean-deviation current coupling of the two motors (paper section 4, eqs. 39-45) and its stability checks.

Each ECU runs one ``MeanDeviationCoupling`` per tick:

    i_p = (iq_own + iq_peer) / 2,   e = i_p - iq_own                      (A)
    u   = kp_scale Kp e + ki_scale wc Ki int(e) dt + kd_scale (Kd / wc) de/dt   (A)

and adds u to this motor's q-current reference. (Kp, Ki, Kd) are the fuzzy gains of Table 1 (``fuzzy-pid``)
or fixed (``pid``); wc (rad/s) is the closed-loop current bandwidth of the ECU's current law.

Choices where the paper is vague (and why):

* Units and scales. In Figure 4 the compensation is a *current* added to the q-current reference, so u is
  in A. Taken literally (Kp in A/A, Ki in 1/s, Kd in s) the paper's gain domains make this loop unstable in
  a sampled bench: the deviation e is fed back through the two closed current loops, a one-tick computation
  delay and a peer value one tick old, and that loop tolerates a proportional gain of only about 1.5-2
  (Kp goes to 5) and a derivative of only about 1/wc (Kd goes to 0.1 s = 31/wc at 1 kHz). So the fuzzy
  gains are used as *normalised* gains with the current-loop time 1/wc as the time base, times three
  scales: ``kp_scale`` 0.15, ``ki_scale`` 0.1, ``kd_scale`` 1.0. With these, every corner of the gain box
  (Kp, Ki, Kd at their domain ends, frozen) leaves a gain margin of about 2 (6 dB) on the reference loop of
  ``difference_loop_gain_margin`` at any ts in [5e-5, 2e-3] s (measured in the tests). The effective Kp is
  then 0.015..0.75 A/A, so the coupling can at most roughly halve a static mismatch.
  (Section 4.2 writes u as a voltage; ``stability_numbers`` recomputes that check exactly as printed.)
* Integral. The state integrated is the integral *term* (A), not ``int e``: with time-varying fuzzy gains
  this keeps the output continuous when Ki changes, and lets the anti-windup clamp the term directly.
  Anti-windup: the term is clamped to +-``integral_limit_a`` and frozen while the output clamp is active in
  the direction the error would push it (conditional integration).
* Derivative. de/dt is the backward difference of e through a first-order low-pass with time constant
  ``1/wc`` (the current loop cannot follow anything faster); the first enabled tick after a reset or a
  disable uses de/dt = 0 (no derivative kick).
* Fuzzy inputs. e and de/dt are scaled into [-3, 3] by ``3 / e_full_scale_a`` and
  ``3 / de_full_scale_a_per_s`` and clipped. e_full_scale_a = 3 A (1 A = one fuzzy unit: the paper's 1-2 A
  transient mismatches span NS..PM); de_full_scale = e_full_scale * wc (a full-scale deviation built up
  within one current-loop time constant saturates de).
* Fixed-gain ``pid``: the fuzzy table's gains at e = de = 0 (Kp 2.55, Ki 1.025, Kd 0.0175) through the same
  scales, i.e. the same PID without the adaptation, so that pid vs fuzzy-pid compares the adaptation and
  not a retuning.
* Disabling (``enabled=False``: coordination cut at a fault, or the peer's frames lost). The output and the
  integral term decay exponentially with ``release_time_s`` (2 ms: no step in the current reference, gone
  within 10 ms), the derivative memory is cleared; re-enabling continues from the decayed integral term.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from controllers.design_targets import current_loop_bandwidth_rad_s
from controllers.fuzzy import (
    INPUT_RANGE,
    OUTPUT_RANGES,
    FuzzyGainTable,
    FuzzyPidInference,
    default_gain_table,
    default_inference,
)

COUPLING_KINDS: tuple[str, ...] = ("none", "pid", "fuzzy-pid")


def fuzzy_gains(e: float, de: float) -> tuple[float, float, float]:
    """The exact Mamdani inference of section 4.1 / Table 1: (Kp, Ki, Kd) for e, de in [-3, 3] (clipped).

    Kp in [0.1, 5], Ki in [0.05, 2], Kd in [0.001, 0.1]. About 0.1 ms per call: for design and tests; the
    per-tick path uses ``controllers.fuzzy.FuzzyGainTable``.
    """
    return default_inference().gains(e, de)


@dataclass(frozen=True)
class CouplingConfig:
    """Configuration of one motor's mean-deviation coupling (currents in A, times in s, rates in rad/s).

    ``current_bandwidth_rad_s``: closed-loop bandwidth wc of the ECU's current law; None = the common
    target of ``controllers.design_targets`` for ``tick_s``. ``de_full_scale_a_per_s``: None =
    ``e_full_scale_a * wc``. ``pid_gains``: (Kp, Ki, Kd) of ``kind="pid"`` in the fuzzy domains' units.
    """

    kind: str = "fuzzy-pid"
    tick_s: float = 1e-3
    current_bandwidth_rad_s: float | None = None
    kp_scale: float = 0.15
    ki_scale: float = 0.1
    kd_scale: float = 1.0
    pid_gains: tuple[float, float, float] = (2.55, 1.025, 0.0175)
    e_full_scale_a: float = 3.0
    de_full_scale_a_per_s: float | None = None
    output_limit_a: float = 5.0
    integral_limit_a: float = 3.0
    release_time_s: float = 2e-3
    table_points: int = 61

    def __post_init__(self) -> None:
        if self.kind not in COUPLING_KINDS:
            raise ValueError(f"coupling kind {self.kind!r} not one of {COUPLING_KINDS}")
        if not (5e-5 * (1 - 1e-9) <= self.tick_s <= 2e-3 * (1 + 1e-9)):
            raise ValueError(f"tick_s={self.tick_s} outside [5e-5, 2e-3] s")
        for name in ("e_full_scale_a", "output_limit_a", "release_time_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0")
        for name in ("kp_scale", "ki_scale", "kd_scale", "integral_limit_a"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"{name} must be >= 0")
        for name in ("current_bandwidth_rad_s", "de_full_scale_a_per_s"):
            value = getattr(self, name)
            if value is not None and not value > 0.0:
                raise ValueError(f"{name} must be > 0 or None")

    @property
    def bandwidth_rad_s(self) -> float:
        """wc used for the gain scales and the derivative filter (rad/s)."""
        if self.current_bandwidth_rad_s is not None:
            return self.current_bandwidth_rad_s
        return current_loop_bandwidth_rad_s(self.tick_s)

    def effective_gains(self, kp: float, ki: float, kd: float) -> tuple[float, float, float]:
        """Fuzzy-domain gains -> the gains applied (A/A, 1/s, s)."""
        wc = self.bandwidth_rad_s
        return (self.kp_scale * kp, self.ki_scale * wc * ki, self.kd_scale * kd / wc)


class MeanDeviationCoupling:
    """One motor's mean-deviation compensation, fixed sample time ``config.tick_s``; plain floats per tick.

    ``gains`` holds the last fuzzy-domain (Kp, Ki, Kd); ``output_a`` the last compensation (A).
    """

    def __init__(self, config: CouplingConfig | None = None, table: FuzzyGainTable | None = None):
        self.config = config or CouplingConfig()
        c = self.config
        self._table = None
        if c.kind == "fuzzy-pid":
            self._table = table or default_gain_table(c.table_points)
        wc = c.bandwidth_rad_s
        de_full = c.de_full_scale_a_per_s or c.e_full_scale_a * wc
        self._e_to_fuzzy = 3.0 / c.e_full_scale_a
        self._de_to_fuzzy = 3.0 / de_full
        self._kp_unit = c.kp_scale
        self._ki_unit = c.ki_scale * wc * c.tick_s  # per tick
        self._kd_unit = c.kd_scale / wc
        tau = 1.0 / wc
        self._filter_a = tau / (tau + c.tick_s)
        self._filter_b = 1.0 / (tau + c.tick_s)
        self._release = math.exp(-c.tick_s / c.release_time_s)
        self.reset()

    def reset(self) -> None:
        """Forget all state (integral term, derivative memory, last output)."""
        self._integral_a = 0.0
        self._de_a_per_s = 0.0
        self._e_prev_a: float | None = None
        self.output_a = 0.0
        self.gains = (0.0, 0.0, 0.0) if self.config.kind == "none" else tuple(self.config.pid_gains)

    def step(self, iq_own_a: float, iq_peer_a: float, enabled: bool) -> float:
        """One tick: returns the compensation (A) to add to this motor's q-current reference."""
        if self._table is None and self.config.kind == "none":
            return 0.0
        if not enabled:
            self._integral_a *= self._release
            self.output_a *= self._release
            self._e_prev_a = None
            self._de_a_per_s = 0.0
            return self.output_a
        e = 0.5 * (iq_own_a + iq_peer_a) - iq_own_a
        if not math.isfinite(e):
            raise ValueError(f"coupling inputs must be finite, got {iq_own_a!r}, {iq_peer_a!r}")
        if self._e_prev_a is not None:
            self._de_a_per_s = self._filter_a * self._de_a_per_s + self._filter_b * (e - self._e_prev_a)
        self._e_prev_a = e
        de = self._de_a_per_s
        if self._table is not None:
            self.gains = self._table.gains(e * self._e_to_fuzzy, de * self._de_to_fuzzy)
        kp, ki, kd = self.gains
        limit = self.config.output_limit_a
        pd = self._kp_unit * kp * e + self._kd_unit * kd * de
        unclamped = pd + self._integral_a
        if not ((unclamped >= limit and e > 0.0) or (unclamped <= -limit and e < 0.0)):
            integral = self._integral_a + self._ki_unit * ki * e
            il = self.config.integral_limit_a
            self._integral_a = il if integral > il else -il if integral < -il else integral
        u = pd + self._integral_a
        self.output_a = limit if u > limit else -limit if u < -limit else u
        return self.output_a


def difference_loop_spectral_radius(
    config: CouplingConfig,
    gains: tuple[float, float, float],
    loop_gain: float = 1.0,
    r_ohm: float = 0.958,
    lq_h: float = 3.95e-4,
) -> float:
    """Spectral radius of the linearised current-*difference* loop of two identical motors, gains frozen.

    Reference loop (stated model, not the bench): each motor is the first-order current plant
    ``Lq di/dt + R i = v`` (exact ZOH), under a PI designed for wc (Kp = Lq wc, Ki = R wc), with a one-tick
    computation delay; each coupling sees the peer's current one tick late. For the difference
    d = iq1 - iq2 the demand cancels and e1 - e2 = -(d_k + d_{k-1}) / 2. ``loop_gain`` multiplies the whole
    compensation (used for the gain margin). < 1 means stable.
    """
    c = config
    ts = c.tick_s
    wc = c.bandwidth_rad_s
    kp, ki, kd = c.effective_gains(*gains)
    kp_pi, ki_pi = lq_h * wc, r_ohm * wc
    a = math.exp(-r_ohm / lq_h * ts)
    b = (1.0 - a) / r_ohm
    tau = 1.0 / wc
    fa, fb = tau / (tau + ts), 1.0 / (tau + ts)

    def step(state: np.ndarray) -> list[float]:
        d, x_pi, v_pending, d_prev, e_prev, de_f, integral = state
        ed = -0.5 * (d + d_prev)
        de_new = fa * de_f + fb * (ed - e_prev)
        integral_new = integral + ki * ts * ed
        u = loop_gain * (kp * ed + kd * de_new + integral_new)
        err = u - d
        x_pi_new = x_pi + ki_pi * ts * err
        v = kp_pi * err + x_pi_new
        return [a * d + b * v_pending, x_pi_new, v, d, ed, de_new, integral_new]

    matrix = np.array([step(row) for row in np.eye(7)]).T
    return float(np.abs(np.linalg.eigvals(matrix)).max())


def difference_loop_gain_margin(
    config: CouplingConfig, r_ohm: float = 0.958, lq_h: float = 3.95e-4, max_margin: float = 100.0
) -> float:
    """Smallest factor, over the 8 corners of the fuzzy gain box (or the fixed ``pid`` gains), by which
    the compensation can be multiplied before the reference difference loop
    (``difference_loop_spectral_radius``) goes unstable; 0 if it is unstable as configured."""
    if config.kind == "none":
        return math.inf
    if config.kind == "pid":
        corners: list[tuple[float, float, float]] = [config.pid_gains]
    else:
        corners = [(kp, ki, kd) for kp, ki, kd in itertools.product(*OUTPUT_RANGES)]
    worst = max_margin
    for gains in corners:
        if difference_loop_spectral_radius(config, gains, 1.0, r_ohm, lq_h) >= 1.0:
            return 0.0
        lo, hi = 1.0, max_margin
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            if difference_loop_spectral_radius(config, gains, mid, r_ohm, lq_h) < 1.0:
                lo = mid
            else:
                hi = mid
        worst = min(worst, lo)
    return worst


@dataclass(frozen=True)
class StabilityNumbers:
    """The numbers of the paper's section 4.2.4 (its units: R in ohm, L in H, gains as printed)."""

    margin: float
    """R + Kp_min - rho_d / 2 (must be > 0)."""
    alpha_candidates: tuple[float, float]
    """(2 margin / Lq, 2 Ki_min), eq. 56."""
    alpha_f: float
    lambda_f: float
    """margin / Ki_min, eq. 54."""

    @property
    def stable(self) -> bool:
        return self.margin > 0.0 and self.alpha_f > 0.0 and self.lambda_f > 0.0


def stability_numbers(
    r_ohm: float = 0.958,
    lq_h: float = 3.95e-4,
    kp_min: float = OUTPUT_RANGES[0][0],
    ki_min: float = OUTPUT_RANGES[1][0],
    rho_d: float = 0.1,
) -> StabilityNumbers:
    """Recompute the stability condition of section 4.2.3-4.2.4 (defaults: the paper's values)."""
    margin = r_ohm + kp_min - rho_d / 2.0
    candidates = (2.0 * margin / lq_h, 2.0 * ki_min)
    return StabilityNumbers(margin, candidates, min(candidates), margin / ki_min)


@dataclass(frozen=True)
class GainBounds:
    """Measured bounds of the fuzzy gains (eqs. 46-47) over a grid of the scaled input square.

    ``minimum``/``maximum``: per gain (Kp, Ki, Kd); ``slope_e``/``slope_de``: the largest |dK/de_s| and
    |dK/dde_s| per fuzzy unit (finite differences), so that |dK/dt| <= slope_e |de_s/dt| +
    slope_de |d(de_s)/dt| gives rho for any bound on the input rates.
    """

    minimum: tuple[float, float, float]
    maximum: tuple[float, float, float]
    slope_e: tuple[float, float, float]
    slope_de: tuple[float, float, float]


def gain_bounds(inference: FuzzyPidInference | None = None, points: int = 121) -> GainBounds:
    """Evaluate the exact inference on a ``points`` x ``points`` grid and return its bounds."""
    inference = inference or default_inference()
    axis = np.linspace(*INPUT_RANGE, points)
    ee, dd = np.meshgrid(axis, axis, indexing="ij")
    values = inference.gains_grid(ee.ravel(), dd.ravel()).reshape(3, points, points)
    h = axis[1] - axis[0]
    slope_e = np.abs(np.diff(values, axis=1)).max(axis=(1, 2)) / h
    slope_de = np.abs(np.diff(values, axis=2)).max(axis=(1, 2)) / h

    def triple(v: np.ndarray) -> tuple[float, float, float]:
        return float(v[0]), float(v[1]), float(v[2])

    return GainBounds(
        triple(values.min(axis=(1, 2))), triple(values.max(axis=(1, 2))), triple(slope_e), triple(slope_de)
    )
