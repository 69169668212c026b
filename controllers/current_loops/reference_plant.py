"""The reference current-axis plant the laws are checked on: first-order R-L, ZOH, one-sample delay.

``i[k+1] = a i[k] + b (v[k-1] - v_ff[k-1] - d[k])``: the law's command of tick k acts during tick k+1; the
feedforward the FOC adds (``v_ff``) exactly cancels the back-EMF it was computed for, and ``d`` (V) is
whatever the feedforward misses (parameter error, load step, open-phase disturbance), held constant over
a tick. Used by the tests, the benchmark script and (vectorised, in :mod:`controllers.tuning`) by SADE.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from controllers.current_loops.base import CurrentLoop
from controllers.current_loops.plant_model import AxisPlant


@dataclass
class AxisRun:
    """Per-tick samples (lists): t_s, i_ref_a, i_a (sampled current), v_v (commanded total voltage)."""

    t_s: list[float] = field(default_factory=list)
    i_ref_a: list[float] = field(default_factory=list)
    i_a: list[float] = field(default_factory=list)
    v_v: list[float] = field(default_factory=list)


def simulate_axis(
    loop: CurrentLoop,
    plant: AxisPlant,
    tick_s: float,
    n_ticks: int,
    i_ref_a: Callable[[float], float],
    v_dist_v: Callable[[float], float] = lambda t: 0.0,
    v_limit_v: float = 27.7,
    v_ff_v: float = 0.0,
) -> AxisRun:
    """Closed loop of ``loop`` on the true ``plant`` for ``n_ticks`` ticks; v_limit 27.7 V = 48 V/sqrt(3)."""
    disc = plant.discrete(tick_s)
    run = AxisRun()
    i = 0.0
    v_applied_fb = 0.0  # feedback part commanded in the previous tick, acting now
    for k in range(n_ticks):
        t = k * tick_s
        ref = i_ref_a(t)
        v = loop.step(ref, i, v_ff_v, v_limit_v)
        run.t_s.append(t)
        run.i_ref_a.append(ref)
        run.i_a.append(i)
        run.v_v.append(v)
        i = disc.a * i + disc.b_a_per_v * (v_applied_fb - v_dist_v(t))
        v_applied_fb = v - v_ff_v
    return run
