"""``make_current_loop(kind, axis, motor, ts)``: the one place that turns a kind name into a law."""

from __future__ import annotations

from controllers.current_loops.base import CurrentLoop
from controllers.current_loops.hinf import HinfCurrentLoop
from controllers.current_loops.pi import PiCurrentLoop, PiGains
from controllers.current_loops.plant_model import MotorNominal
from controllers.current_loops.stsmc import StsmcConfig, StsmcCurrentLoop

KINDS = ("pi", "stsmc", "hinf", "sade-stsmc")


def make_current_loop(
    kind: str,
    axis: str,
    motor: MotorNominal,
    tick_s: float,
    *,
    stsmc_discretisation: str = "explicit",
    pi_anti_windup: bool = True,
    pi_bandwidth_rad_s: float | None = None,
    **stsmc_overrides,
) -> CurrentLoop:
    """Build the ``axis`` ("d" or "q") loop of ``kind`` for ``motor`` (nominal) at sample time ``tick_s`` (s).

    ``stsmc``: alpha = bandwidth target, (gamma, beta) = the stability floor of the stated disturbance
    bound; ``sade-stsmc``: the same law with (gamma, beta) read from ``controllers/data/
    sade_stsmc_gains.json`` (nearest tuned ts). ``stsmc_discretisation`` is "explicit" (the paper's
    sat(s/phi) form, default) or "implicit"; other keyword arguments override StsmcConfig fields.
    ``pi``: ``pi_anti_windup`` (default on) and ``pi_bandwidth_rad_s`` (None = the common target).
    """
    plant = motor.axis(axis)
    if kind == "pi":
        gains = PiGains.design(plant, tick_s, pi_bandwidth_rad_s)
        return PiCurrentLoop(gains, tick_s, anti_windup=pi_anti_windup)
    if kind == "hinf":
        return HinfCurrentLoop.from_stored(plant, tick_s)
    if kind in ("stsmc", "sade-stsmc"):
        overrides: dict[str, float | str] = {"discretisation": stsmc_discretisation}
        if kind == "sade-stsmc":
            from controllers.current_loops.sade_gains import load_sade_gains

            overrides.update(load_sade_gains(tick_s, stsmc_discretisation))
        overrides.update(stsmc_overrides)
        return StsmcCurrentLoop(plant, tick_s, StsmcConfig.default(plant, tick_s, **overrides))
    raise ValueError(f"unknown current-loop kind {kind!r}; choose one of {KINDS}")
