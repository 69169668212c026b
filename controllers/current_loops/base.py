"""What every current law offers the FOC: one axis, one tick, plain floats."""

from __future__ import annotations

from abc import ABC, abstractmethod


class CurrentLoop(ABC):
    """One axis current loop with a fixed sample time.

    ``step(i_ref_a, i_meas_a, v_ff_v, v_limit_v)`` takes the reference and the current sampled at tick k
    (A), the feedforward voltage the FOC adds (V: decoupling and back-EMF, the same for every law) and
    the voltage available on this axis at this tick (V, > 0). It returns the total axis voltage command
    (V), ``v_ff_v`` included, inside ``[-v_limit_v, v_limit_v]``; the bench applies it during tick k+1.
    Every law handles the limit with its own anti-windup and remembers what it actually commanded.
    """

    tick_s: float

    @abstractmethod
    def reset(self) -> None:
        """Forget all internal state (integrators, memories of past commands)."""

    @abstractmethod
    def step(self, i_ref_a: float, i_meas_a: float, v_ff_v: float, v_limit_v: float) -> float:
        """One tick; see the class docstring."""


def clamp(x: float, lo: float, hi: float) -> float:
    """``x`` limited to ``[lo, hi]`` (plain floats)."""
    return lo if x < lo else hi if x > hi else x
