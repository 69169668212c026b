"""jDE (Brest et al., IEEE TEVC 2006): rand/1/bin with per-individual self-adapted F and CR.

For comparison with SaDE at the same budget. Each individual carries (F_i, CR_i), initially (0.5, 0.9);
before building its trial, F_i is redrawn as ``0.1 + 0.9 U`` with probability 0.1 and CR_i as ``U`` with
probability 0.1; a trial that wins keeps its new values. Boundary clipping, vectorised, seeded.
"""

from __future__ import annotations

import numpy as np

from controllers.sade import (
    Objective,
    OptimizeResult,
    as_bounds,
    binomial_crossover,
    distinct_indices,
    evaluate,
)


def jde(
    f: Objective,
    bounds,
    *,
    pop: int = 30,
    generations: int = 50,
    seed: int = 0,
    tau_f: float = 0.1,
    tau_cr: float = 0.1,
) -> OptimizeResult:
    lo, hi = as_bounds(bounds)
    d = lo.size
    rng = np.random.default_rng(seed)
    x = lo + rng.random((pop, d)) * (hi - lo)
    fx = evaluate(f, x)
    f_i = np.full(pop, 0.5)
    cr_i = np.full(pop, 0.9)
    history: list[float] = []
    for _ in range(generations):
        f_new = np.where(rng.random(pop) < tau_f, 0.1 + 0.9 * rng.random(pop), f_i)
        cr_new = np.where(rng.random(pop) < tau_cr, rng.random(pop), cr_i)
        r = distinct_indices(rng, pop, 3)
        mutant = x[r[:, 0]] + f_new[:, None] * (x[r[:, 1]] - x[r[:, 2]])
        trial = np.clip(binomial_crossover(rng, x, mutant, cr_new), lo, hi)
        ft = evaluate(f, trial)
        win = ft <= fx
        x = np.where(win[:, None], trial, x)
        fx = np.where(win, ft, fx)
        f_i = np.where(win, f_new, f_i)
        cr_i = np.where(win, cr_new, cr_i)
        history.append(float(fx.min()))
    i = int(np.argmin(fx))
    return OptimizeResult(
        x=x[i].copy(), fun=float(fx[i]), history=history, nfev=pop * (generations + 1), nit=generations
    )
