"""The ECU's nominal knowledge of its motor and the discrete current-axis model derived from it.

Pure floats, no numpy: loaded by the ECU process at start-up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from controllers.design_targets import check_sample_time


@dataclass(frozen=True)
class MotorNominal:
    """Nominal PMSM parameters as the ECU knows them (may differ from the plant's truth).

    r_ohm: stator resistance (ohm); ld_h, lq_h: dq inductances (H); psi_f_wb: PM flux linkage (Wb);
    pole_pairs: number of pole pairs.
    """

    r_ohm: float = 0.958
    ld_h: float = 3.95e-4
    lq_h: float = 3.95e-4
    psi_f_wb: float = 0.07
    pole_pairs: int = 4

    def axis(self, axis: str) -> AxisPlant:
        """The first-order R-L model of the ``"d"`` or ``"q"`` axis."""
        if axis == "d":
            return AxisPlant(self.r_ohm, self.ld_h)
        if axis == "q":
            return AxisPlant(self.r_ohm, self.lq_h)
        raise ValueError(f"axis must be 'd' or 'q', not {axis!r}")


@dataclass(frozen=True)
class AxisPlant:
    """One current axis after the cross-coupling/back-EMF feedforward: ``L di/dt = v_fb - R i``."""

    r_ohm: float
    l_h: float

    def __post_init__(self) -> None:
        if not (self.r_ohm > 0 and self.l_h > 0):
            raise ValueError("R and L must be positive")

    def discrete(self, tick_s: float) -> DiscreteAxis:
        """Zero-order-hold discretisation at sample time ``tick_s`` (s)."""
        check_sample_time(tick_s)
        a = math.exp(-self.r_ohm * tick_s / self.l_h)
        return DiscreteAxis(
            tick_s=tick_s, a=a, b_a_per_v=(1.0 - a) / self.r_ohm, r_ohm=self.r_ohm, l_h=self.l_h
        )


@dataclass(frozen=True)
class DiscreteAxis:
    """``i[k+1] = a i[k] + b v[k]`` (ZOH exact); the bench adds one sample of delay: ``v[k] = u[k-1]``.

    ``l_eff_h = R ts / (1 - a)`` is the inductance for which the forward-Euler form
    ``l_eff (i[k+1] - i[k]) / ts = v - R i[k]`` is exact; it tends to L as ts -> 0 and is 2.7 L at
    1 ms (the electrical time constant, 0.41 ms, is shorter than the tick).
    """

    tick_s: float
    a: float
    b_a_per_v: float
    r_ohm: float
    l_h: float

    @property
    def l_eff_h(self) -> float:
        return self.r_ohm * self.tick_s / (1.0 - self.a)
