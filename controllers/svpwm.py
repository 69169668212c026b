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
    """
    va = v_alpha_v
    vb = -0.5 * v_alpha_v + 0.5 * SQRT3 * v_beta_v
    vc = -0.5 * v_alpha_v - 0.5 * SQRT3 * v_beta_v
    hi = va if va > vb else vb
    hi = hi if hi > vc else vc
    lo = va if va < vb else vb
    lo = lo if lo < vc else vc
    offset = 0.5 - 0.5 * (hi + lo) / vdc_v
    inv = 1.0 / vdc_v
    da = va * inv + offset
    db = vb * inv + offset
    dc = vc * inv + offset
    return (
        0.0 if da < 0.0 else 1.0 if da > 1.0 else da,
        0.0 if db < 0.0 else 1.0 if db > 1.0 else db,
        0.0 if dc < 0.0 else 1.0 if dc > 1.0 else dc,
    )
