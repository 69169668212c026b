#!/usr/bin/env python3
"""SaDE vs scipy's differential_evolution vs jDE at an equal evaluation budget (pop x (generations+1)),
on sphere, Rastrigin and Rosenbrock (2-D and 10-D) and on the real objective (STSMC gains on the offline
current-loop model). Prints median / best / worst over the seeds.

Usage: .venv/bin/python scripts/compare_optimizers.py [--seeds 10] [--pop 30] [--generations 50]
"""

from __future__ import annotations

import argparse

import numpy as np

from controllers.current_loops import MotorNominal
from controllers.current_loops.stsmc import st_gain_bounds
from controllers.jde import jde
from controllers.sade import sade
from controllers.tuning import evaluate_gains, objective


def sphere(x):
    return np.sum(x * x, axis=1)


def rastrigin(x):
    return 10.0 * x.shape[1] + np.sum(x * x - 10.0 * np.cos(2.0 * np.pi * x), axis=1)


def rosenbrock(x):
    return np.sum(100.0 * (x[:, 1:] - x[:, :-1] ** 2) ** 2 + (1.0 - x[:, :-1]) ** 2, axis=1)


def scipy_de(f, bounds, pop, generations, seed):
    from scipy.optimize import differential_evolution

    d = len(bounds)
    res = differential_evolution(
        lambda x: f(x.T),
        bounds,
        popsize=max(1, pop // d),
        maxiter=generations,
        tol=0.0,
        atol=0.0,
        polish=False,
        seed=seed,
        vectorized=True,
        updating="deferred",
        init="random",
    )
    return res.fun, res.x, res.nfev


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--pop", type=int, default=30)
    parser.add_argument("--generations", type=int, default=50)
    parser.add_argument("--ts", type=float, default=1e-3)
    args = parser.parse_args(argv)
    pop, gens, seeds = args.pop, args.generations, range(args.seeds)
    print(f"budget {pop * (gens + 1)} evaluations, {args.seeds} seeds; median [best, worst]")
    plant = MotorNominal().axis("q")
    problems = [
        (f"{f.__name__}-{d}", f, [(-5.12, 5.12)] * d)
        for f in (sphere, rastrigin, rosenbrock)
        for d in (2, 10)
    ]
    for disc in ("explicit", "implicit"):
        problems.append(
            (
                f"stsmc-J-{disc}-ts{args.ts:g}",
                objective(plant, args.ts, disc),
                st_gain_bounds(plant.l_h).as_list(),
            )
        )
    for name, f, bounds in problems:
        rows = {
            "SaDE": [sade(f, bounds, pop=pop, generations=gens, seed=s).fun for s in seeds],
            "jDE": [jde(f, bounds, pop=pop, generations=gens, seed=s).fun for s in seeds],
            "scipy-DE": [scipy_de(f, bounds, pop, gens, s)[0] for s in seeds],
        }
        cells = "  ".join(f"{k} {np.median(v):.4g} [{min(v):.3g}, {max(v):.3g}]" for k, v in rows.items())
        print(f"{name:28s} {cells}")
        if name.startswith("stsmc"):
            disc = name.split("-")[2]
            x = sade(f, bounds, pop=pop, generations=gens, seed=0).x
            s = evaluate_gains(x[None, :], plant, args.ts, discretisation=disc)
            print(
                f"{'':28s} SaDE seed 0: gamma={x[0]:.0f} beta={x[1]:.3g}  J={s.j[0]:.4f} = int|e| {s.iae[0]:.4f} A s"
                f" + 0.1 int|u| {0.1 * s.effort[0]:.4f}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
