"""Discrete PI current loop placed on the delayed, ZOH-discretised R-L axis.

Design (pole placement on the discretised plant with the one-sample delay):
plant ``P(z) = b / (z - a) * 1/z``; controller ``C(z) = Kp (z - a) / (z - 1)`` whose zero cancels the
plant pole, so the loop is ``Kp b / (z (z - 1))`` and the closed loop ``K / (z^2 - z + K)`` with
``K = Kp b``. ``K = p (1 - p)`` puts the dominant (real) closed-loop pole at ``p = exp(-wb ts)``, wb being
the common bandwidth target of :mod:`controllers.design_targets`; the second pole is at ``1 - p``.
Both are real for every supported ts (wb ts = pi/10 gives p = 0.73), so a reference step has no
overshoot. Equivalent continuous gains: proportional ``Kp`` (V/A) and integral ``Kp (1 - a) / ts``
(V/(A s)).

Anti-windup: the velocity form ``u[k] = u[k-1] + Kp (e[k] - a e[k-1])`` on the feedback part, with
``u[k-1]`` the feedback voltage *actually applied* after the limit (back-calculation with unit gain),
so the integrator never runs past the voltage limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from controllers.current_loops.base import KernelLoop, law_block
from controllers.current_loops.plant_model import AxisPlant
from controllers.design_targets import current_loop_bandwidth_rad_s


@dataclass(frozen=True)
class PiGains:
    """``C(z) = kp_v_per_a (z - zero) / (z - 1)``."""

    kp_v_per_a: float
    zero: float

    @classmethod
    def design(cls, plant: AxisPlant, tick_s: float, bandwidth_rad_s: float | None = None) -> PiGains:
        disc = plant.discrete(tick_s)
        wb = current_loop_bandwidth_rad_s(tick_s) if bandwidth_rad_s is None else bandwidth_rad_s
        p = math.exp(-wb * tick_s)
        if not 0.5 <= p < 1.0:
            raise ValueError(f"bandwidth {wb} rad/s too high for ts {tick_s} s (needs exp(-wb ts) >= 0.5)")
        return cls(kp_v_per_a=p * (1.0 - p) / disc.b_a_per_v, zero=disc.a)


class PiCurrentLoop(KernelLoop):
    """PI law of the module docstring. ``anti_windup=False`` is the textbook PI without it (the paper's
    baseline as its 83-101 A peaks suggest): the integral state keeps the unlimited voltage, so it runs
    past the inverter's limit while the current cannot follow and overshoots when the limit lets go."""

    def __init__(self, gains: PiGains, tick_s: float, *, anti_windup: bool = True) -> None:
        self.gains = gains
        self.tick_s = tick_s
        self.anti_windup = anti_windup
        self._init_kernel()

    def kernel_block(self) -> list[float]:
        """[kind, kp, zero, anti-windup]; state: the feedback voltage (V) and the last error (A).
        ``u_fb = u_fb_prev + kp (e - zero e_prev)``, ``v = clamp(v_ff + u_fb)``, ``u_fb_prev = v - v_ff``
        with anti-windup (else ``u_fb``)."""
        from controllers.io_kernel import KIND_PI

        g = self.gains
        return law_block(KIND_PI, [g.kp_v_per_a, g.zero, 1.0 if self.anti_windup else 0.0])
