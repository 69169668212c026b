"""SaDE (Qin & Suganthan, IEEE CEC 2005) and the shared pieces of the differential-evolution tuners.

SaDE, as the paper's section 3.2 uses it:
* two strategies, ``rand/1/bin``: ``V = X_r1 + F (X_r2 - X_r3)``, and ``current-to-best/2/bin``:
  ``V = X_i + F (X_best - X_i) + F (X_r1 - X_r2)`` (paper eq. 35), picked per individual with probability
  p1 / 1 - p1; p1 starts at 0.5 and after every learning period (50 generations) becomes
  ``ns1 (ns2 + nf2) / (ns2 (ns1 + nf1) + ns1 (ns2 + nf2))`` from the successes/failures counted in it;
* ``F ~ N(0.5, 0.3)`` per individual and generation (not truncated, as in the original);
* ``CR ~ N(CRm, 0.1)`` clipped to [0, 1], redrawn every 5 generations; CRm (start 0.5) becomes the mean of
  the CR values of successful trials every 25 generations (kept when there were none);
* binomial crossover with one forced coordinate, boundary clipping (the paper's "boundary absorption"),
  greedy selection (trial wins ties);
* vectorised: ``f`` gets the whole (N, D) trial population once per generation; seeded numpy Generator.
Budget: ``pop`` initial evaluations plus ``pop`` per generation.
With 50 generations and a learning period of 50 the strategy probabilities are updated once, at the end;
``learning_period`` is a parameter for longer runs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

Objective = Callable[[np.ndarray], np.ndarray]


@dataclass
class OptimizeResult:
    """x: best point (D,); fun: its value; history: best value after each generation (length
    generations); nfev: objective evaluations; nit: generations; info: algorithm-specific traces."""

    x: np.ndarray
    fun: float
    history: list[float]
    nfev: int
    nit: int
    info: dict = field(default_factory=dict)


def as_bounds(bounds) -> tuple[np.ndarray, np.ndarray]:
    b = np.asarray(bounds, dtype=float)
    if b.ndim != 2 or b.shape[1] != 2 or np.any(b[:, 0] >= b[:, 1]):
        raise ValueError("bounds must be a sequence of (low, high) pairs with low < high")
    return b[:, 0], b[:, 1]


def evaluate(f: Objective, x: np.ndarray) -> np.ndarray:
    y = np.asarray(f(x), dtype=float).reshape(-1)
    if y.shape[0] != x.shape[0]:
        raise ValueError(f"objective returned {y.shape[0]} values for {x.shape[0]} points")
    return np.where(np.isfinite(y), y, np.inf)


def distinct_indices(rng: np.random.Generator, pop: int, k: int) -> np.ndarray:
    """(pop, k) indices, each row k distinct values different from the row index."""
    keys = rng.random((pop, pop))
    keys[np.arange(pop), np.arange(pop)] = np.inf
    return np.argsort(keys, axis=1)[:, :k]


def binomial_crossover(
    rng: np.random.Generator, target: np.ndarray, mutant: np.ndarray, cr: np.ndarray
) -> np.ndarray:
    n, d = target.shape
    mask = rng.random((n, d)) < cr[:, None]
    mask[np.arange(n), rng.integers(0, d, n)] = True
    return np.where(mask, mutant, target)


def sade(
    f: Objective,
    bounds,
    *,
    pop: int = 30,
    generations: int = 50,
    seed: int = 0,
    learning_period: int = 50,
    cr_period: int = 5,
    crm_period: int = 25,
) -> OptimizeResult:
    """Minimise ``f`` ((N, D) -> N values) over the box ``bounds`` with SaDE; see the module docstring."""
    if pop < 5:
        raise ValueError("SaDE needs pop >= 5 (current-to-best/2 uses 3 other individuals)")
    lo, hi = as_bounds(bounds)
    d = lo.size
    rng = np.random.default_rng(seed)
    x = lo + rng.random((pop, d)) * (hi - lo)
    fx = evaluate(f, x)
    nfev = pop
    p1 = 0.5
    ns = np.zeros(2)
    nf = np.zeros(2)
    crm = 0.5
    cr = np.clip(rng.normal(crm, 0.1, pop), 0.0, 1.0)
    cr_successes: list[np.ndarray] = []
    history: list[float] = []
    p1_history: list[float] = []
    crm_history: list[float] = []
    for gen in range(1, generations + 1):
        if gen > 1 and (gen - 1) % cr_period == 0:
            cr = np.clip(rng.normal(crm, 0.1, pop), 0.0, 1.0)
        use_rand1 = rng.random(pop) < p1
        f_scale = rng.normal(0.5, 0.3, pop)[:, None]
        r = distinct_indices(rng, pop, 3)
        best = x[np.argmin(fx)]
        mutant_rand1 = x[r[:, 0]] + f_scale * (x[r[:, 1]] - x[r[:, 2]])
        mutant_ctb2 = x + f_scale * (best - x) + f_scale * (x[r[:, 0]] - x[r[:, 1]])
        mutant = np.where(use_rand1[:, None], mutant_rand1, mutant_ctb2)
        trial = np.clip(binomial_crossover(rng, x, mutant, cr), lo, hi)
        ft = evaluate(f, trial)
        nfev += pop
        win = ft <= fx
        for k, chosen in enumerate((use_rand1, ~use_rand1)):
            ns[k] += np.count_nonzero(win & chosen)
            nf[k] += np.count_nonzero(~win & chosen)
        cr_successes.append(cr[win])
        x = np.where(win[:, None], trial, x)
        fx = np.where(win, ft, fx)
        if gen % learning_period == 0:
            denom = ns[1] * (ns[0] + nf[0]) + ns[0] * (ns[1] + nf[1])
            if denom > 0:
                p1 = float(ns[0] * (ns[1] + nf[1]) / denom)
            ns[:] = 0
            nf[:] = 0
        if gen % crm_period == 0:
            good = np.concatenate(cr_successes)
            if good.size:
                crm = float(good.mean())
            cr_successes = []
        history.append(float(fx.min()))
        p1_history.append(p1)
        crm_history.append(crm)
    i = int(np.argmin(fx))
    return OptimizeResult(
        x=x[i].copy(),
        fun=float(fx[i]),
        history=history,
        nfev=nfev,
        nit=generations,
        info={"p_rand1": p1_history, "cr_mean": crm_history},
    )
