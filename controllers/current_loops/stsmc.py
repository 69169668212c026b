"""Super-twisting sliding-mode current loop (paper section 3.1, eqs. 11-17), explicit and implicit.

Law (paper eq. 17, written for e = i* - i and the sign convention that makes s -> 0):
    s = e + alpha * int(e) dt
    u = R i + w_e psi_f + L (di*/dt + alpha e + gamma |s|^(1/2) sat(s/phi) + nu),  d(nu)/dt = beta sat(s/phi)
so that on the nominal plant ds/dt = -(gamma |s|^(1/2) sat(s/phi) + nu) + disturbance.

Choices where the paper is vague (it worked in continuous time in Simulink):
* Computation delay: the command computed at tick k acts during tick k+1, so the law works on the
  one-step prediction of the nominal model ``i_hat[k+1] = a i[k] + b v_fb[k-1]`` (v_fb the feedback
  voltage it actually commanded last tick). ``e``, ``s`` and the ``R i`` term use ``i_hat``; the
  surface integral integrates the *measured* error ``i* - i[k]``, so that a constant disturbance (which
  biases the prediction by ``b d``) still leaves zero steady-state error.
* Discretisation: with the ZOH-exact inductance ``l_eff = R ts/(1 - a)`` of
  :class:`~controllers.current_loops.plant_model.DiscreteAxis` the law gives, on the nominal plant,
  ``s[k+1] = s[k] - ts w[k]`` exactly; ``w`` is the super-twisting term:
  - ``explicit`` (faithful to the paper): ``w = gamma sqrt|s| sat(s/phi) + nu``,
    ``nu += ts beta sat(s/phi)`` (forward Euler). It chatters when ``ts gamma`` is not small.
  - ``implicit`` (Brogliato, Polyakov & Efimov, IEEE TAC 2020): ``w`` is chosen so that
    ``s+ = s - ts (gamma sqrt|s+| sgn(s+) + nu+)``, ``nu+ = nu + ts beta sgn(s+)`` with the set-valued sign.
    Closed form: ``z = s - ts nu``; if ``|z| <= ts^2 beta`` then ``s+ = 0`` and ``sgn = z/(ts^2 beta)``;
    else ``sqrt|s+| = (-ts gamma + sqrt(ts^2 gamma^2 + 4 (|z| - ts^2 beta)))/2`` with the sign of z. No
    boundary layer is needed (phi is ignored). Written branch-free so that the same code runs on numpy
    arrays (the SADE objective simulates a whole population at once).
* The reference-derivative term ``L di*/dt`` of eq. 17 is off by default (``reference_derivative_ff``):
  on a reference step it makes the loop deadbeat whatever the bandwidth target, which would compare a
  feedforward with feedbacks. ``alpha`` defaults to the common bandwidth target.
* Anti-windup: when the voltage limit bites, int(e) and nu are frozen (conditional integration) and
  the predictor uses the voltage actually commanded.
* Gains: :func:`st_gain_bounds` gives gamma_min/beta_min from a stated disturbance bound (eqs. 24-25).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from controllers.current_loops.base import KernelLoop, law_block
from controllers.current_loops.plant_model import AxisPlant
from controllers.design_targets import current_loop_bandwidth_rad_s

DISCRETISATIONS = ("explicit", "implicit")


@dataclass(frozen=True)
class DisturbanceBound:
    """The matched disturbance the STSMC must reject, as a voltage on the axis.

    A disturbance voltage of ``amplitude_v`` (V) varying at up to ``rate_rad_s`` (rad/s) enters
    ds/dt as ``delta = -d_v / L`` with ``|d(delta)/dt| <= D = amplitude_v * rate_rad_s / L`` (A/s^2).
    Defaults: 2 V (about 5 % of a 48 V link's linear range: the back-EMF and resistance error of a 25 %
    parameter mismatch at a few hundred rad/s electrical) at 150 rad/s (the electrical speed of the
    720 deg motor step).
    """

    amplitude_v: float = 2.0
    rate_rad_s: float = 150.0

    def lipschitz_a_per_s2(self, l_h: float) -> float:
        return self.amplitude_v * self.rate_rad_s / l_h


@dataclass(frozen=True)
class StGainBounds:
    """Box for (gamma, beta): gamma in A^0.5/s, beta in A/s^2."""

    gamma_min: float
    gamma_max: float
    beta_min: float
    beta_max: float

    def as_list(self) -> list[tuple[float, float]]:
        return [(self.gamma_min, self.gamma_max), (self.beta_min, self.beta_max)]


def st_gain_bounds(
    l_h: float, bound: DisturbanceBound = DisturbanceBound(), span: float = 10.0
) -> StGainBounds:
    """Stability box of eqs. 24-28 from the disturbance bound.

    Levant's sufficient condition for ``ds/dt = -gamma sqrt|s| sgn s - nu + delta``, ``|d delta/dt| <= D``:
    ``beta > D`` and ``gamma^2 >= 4 D (beta + D)/(beta - D)``. With the margin ``beta_min = 2 D`` the
    second gives ``gamma_min = sqrt(12 D)``; as ``(beta + D)/(beta - D)`` falls with beta, the whole box
    above (gamma_min, beta_min) satisfies it. Upper bounds (the paper's "practical limits"): ``span``
    times the lower ones (one decade by default); larger gains only buy chattering at these sample rates.
    """
    d = bound.lipschitz_a_per_s2(l_h)
    gamma_min = math.sqrt(12.0 * d)
    beta_min = 2.0 * d
    return StGainBounds(gamma_min, span * gamma_min, beta_min, span * beta_min)


@dataclass(frozen=True)
class StsmcConfig:
    """alpha (1/s): surface integral gain; gamma (A^0.5/s), beta (A/s^2): super-twisting gains;
    phi_a (A): boundary layer of sat(s/phi) (explicit form only)."""

    alpha_per_s: float
    gamma: float
    beta: float
    phi_a: float = 0.5
    discretisation: str = "explicit"
    reference_derivative_ff: bool = False

    def __post_init__(self) -> None:
        if self.discretisation not in DISCRETISATIONS:
            raise ValueError(f"discretisation must be one of {DISCRETISATIONS}, not {self.discretisation!r}")
        if not (self.alpha_per_s > 0 and self.gamma > 0 and self.beta > 0 and self.phi_a > 0):
            raise ValueError("alpha, gamma, beta and phi must be positive")

    @classmethod
    def default(cls, plant: AxisPlant, tick_s: float, **overrides) -> StsmcConfig:
        """alpha = bandwidth target; (gamma, beta) = the stability floor of :func:`st_gain_bounds`."""
        b = st_gain_bounds(plant.l_h)
        kwargs: dict[str, Any] = dict(
            alpha_per_s=current_loop_bandwidth_rad_s(tick_s), gamma=b.gamma_min, beta=b.beta_min
        )
        kwargs.update(overrides)
        return cls(**kwargs)


def super_twisting_term(xp, s, nu, gamma, beta, phi, ts, implicit):
    """(w, nu_next) of the module docstring, for arrays (xp=numpy; the scalar law is the io kernel's)."""
    if implicit:
        thr = ts * ts * beta
        z = s - ts * nu
        hg = ts * gamma
        r = 0.5 * (-hg + (hg * hg + 4.0 * xp.clip(abs(z) - thr, 0.0, math.inf)) ** 0.5)
        sgn = xp.clip(z / thr, -1.0, 1.0)
        s_next = sgn * r * r  # sgn is +-1 whenever r > 0
        return (s - s_next) / ts, nu + ts * beta * sgn
    sat = xp.clip(s / phi, -1.0, 1.0)
    return gamma * abs(s) ** 0.5 * sat + nu, nu + ts * beta * sat


def stsmc_step(xp, state, i_ref, i_meas, v_ff, v_limit, p):
    """One tick of the law; ``state`` = (sigma, nu, v_fb_prev, i_ref_prev), ``p`` = :class:`StsmcParams`.

    Returns (v_command, new_state). Works elementwise on numpy arrays as well as on floats.
    """
    sigma, nu, v_fb_prev, i_ref_prev = state
    i_hat = p.a * i_meas + p.b * v_fb_prev
    e = i_ref - i_hat
    s = e + p.alpha * sigma
    w, nu_next = super_twisting_term(xp, s, nu, p.gamma, p.beta, p.phi, p.ts, p.implicit)
    rate = p.alpha * e + w
    if p.ref_ff:
        rate = rate + (i_ref - i_ref_prev) / p.ts
    v_wanted = v_ff + p.r * i_hat + p.l_eff * rate
    v = xp.clip(v_wanted, -v_limit, v_limit)
    free = v == v_wanted
    sigma = xp.where(free, sigma + p.ts * (i_ref - i_meas), sigma)
    nu = xp.where(free, nu_next, nu)
    return v, (sigma, nu, v - v_ff, i_ref)


@dataclass(frozen=True)
class StsmcParams:
    """Flat numbers used by :func:`stsmc_step` (gamma and beta may be arrays in the vectorised use)."""

    a: float
    b: float
    r: float
    l_eff: float
    ts: float
    alpha: float
    gamma: object
    beta: object
    phi: float
    implicit: bool
    ref_ff: bool

    @classmethod
    def build(
        cls, plant: AxisPlant, tick_s: float, config: StsmcConfig, gamma=None, beta=None
    ) -> StsmcParams:
        d = plant.discrete(tick_s)
        return cls(
            a=d.a,
            b=d.b_a_per_v,
            r=d.r_ohm,
            l_eff=d.l_eff_h,
            ts=tick_s,
            alpha=config.alpha_per_s,
            gamma=config.gamma if gamma is None else gamma,
            beta=config.beta if beta is None else beta,
            phi=config.phi_a,
            implicit=config.discretisation == "implicit",
            ref_ff=config.reference_derivative_ff,
        )


class StsmcCurrentLoop(KernelLoop):
    """STSMC law of the module docstring (one axis; :func:`stsmc_step` is the same law on arrays)."""

    def __init__(self, plant: AxisPlant, tick_s: float, config: StsmcConfig) -> None:
        self.config = config
        self.tick_s = tick_s
        self._params = StsmcParams.build(plant, tick_s, config)
        self._init_kernel()

    def kernel_block(self) -> list[float]:
        """[kind, a, b, r, l_eff, ts, alpha, gamma, beta, phi, implicit, ref_ff]; state: (sigma, nu,
        v_fb_prev, i_ref_prev) as in :func:`stsmc_step`."""
        from controllers.io_kernel import KIND_STSMC

        p = self._params
        flags = [1.0 if p.implicit else 0.0, 1.0 if p.ref_ff else 0.0]
        values = [p.a, p.b, p.r, p.l_eff, p.ts, p.alpha, float(p.gamma), float(p.beta), p.phi, *flags]  # type: ignore[arg-type]
        return law_block(KIND_STSMC, values)
