"""Space-vector PWM by min-max zero-sequence injection: phase voltages -> three duties in [0, 1].

Linear range: ``|v_alpha_beta| <= vdc / sqrt(3)``. Leg a's average voltage (to the negative rail) is
``duty_a * vdc``; with the zero sequence ``v0 = -(max + min)/2`` added to all three phases the average
phase-to-neutral voltages are exactly the commanded ``va, vb, vc`` (they sum to zero).
"""

from __future__ import annotations

SQRT3 = 3.0**0.5


def svpwm_duties(v_alpha_v: float, v_beta_v: float, vdc_v: float) -> tuple[float, float, float]:
    """Duties (0..1) of legs a, b, c for the alpha-beta voltage (V) on a DC link ``vdc_v`` (V).

    Outside the linear range the duties are clipped to [0, 1] (the FOC's circle limit keeps it inside).
    The arithmetic is :func:`controllers.io_kernel.svpwm` (the FOC's compiled sample runs it), here its
    plain-Python form: one call from Python is not worth a numba dispatch (nor its first cache load).
    """
    from controllers._jit import reference_io_kernel

    return reference_io_kernel().svpwm(v_alpha_v, v_beta_v, vdc_v)
