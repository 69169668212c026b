"""The SADE objective for the STSMC gains on the offline current-loop model, and the tuning run.

Offline model (vectorised over the population: N controllers simulated at once with numpy): the
reference axis of :mod:`controllers.current_loops.reference_plant` (first-order R-L, ZOH, one-sample
delay) with
* reference steps 0 -> 10 A at 5 ms and 10 -> 20 A at 50 ms (the paper's 10 Nm and 20 Nm load steps
  seen by the current loop);
* a back-EMF ``back_emf_v`` that the FOC feedforward cancels (it appears in |u|, as in the bench);
* a disturbance voltage step of ``dist_step_v`` at 30 ms (what the feedforward misses: parameter
  error, load change);
* from 70 ms an open-phase-like disturbance ``open_phase_v * max(0, cos(w_e t))`` (the half-wave a lost
  upper switch removes, at electrical speed ``omega_e_rad_s``).
Objective (paper eq. 29, a = 1, b = 0.1): ``J = sum(a |e| + b |u|) ts`` with e = i* - i (A, sampled)
and u the total axis voltage commanded (V). With ~20 A through 0.958 ohm, ``b |u|`` is about 2 per
second of run against ``|e|`` of a few hundredths: J is dominated by the effort every stabilising law
must spend, and is nearly flat in (gamma, beta); :func:`evaluate_gains` therefore also returns the
integral of |e| alone, which is what separates gains.

Bounds: :func:`controllers.current_loops.stsmc.st_gain_bounds` (eqs. 24-28 from the stated
disturbance bound). The tuned gains go to ``controllers/data/sade_stsmc_gains.json`` (per ts and
discretisation), read by the ``sade-stsmc`` kind. Run: ``python -m controllers.tuning``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, dataclass

import numpy as np

from controllers.current_loops.plant_model import AxisPlant, MotorNominal
from controllers.current_loops.sade_gains import GAINS_FILE
from controllers.current_loops.stsmc import StsmcConfig, StsmcParams, st_gain_bounds, stsmc_step
from controllers.sade import sade

WEIGHT_ERROR = 1.0
WEIGHT_EFFORT = 0.1
TUNED_TS_S = (5e-5, 1e-4, 2e-4, 5e-4, 1e-3, 2e-3)


@dataclass(frozen=True)
class OfflineScenario:
    """The offline current-loop test of the module docstring (times in s, currents in A, voltages in V)."""

    duration_s: float = 0.1
    step1_t_s: float = 0.005
    step1_a: float = 10.0
    step2_t_s: float = 0.05
    step2_a: float = 20.0
    back_emf_v: float = 5.0
    dist_step_t_s: float = 0.03
    dist_step_v: float = 2.0
    open_phase_t_s: float = 0.07
    open_phase_v: float = 3.0
    omega_e_rad_s: float = 150.0
    v_limit_v: float = 48.0 / math.sqrt(3.0)

    def signals(self, tick_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(i_ref_a, v_dist_v) per tick."""
        t = np.arange(int(round(self.duration_s / tick_s))) * tick_s
        i_ref = np.where(t >= self.step2_t_s, self.step2_a, np.where(t >= self.step1_t_s, self.step1_a, 0.0))
        dist = np.where(t >= self.dist_step_t_s, self.dist_step_v, 0.0)
        dist = dist + np.where(
            t >= self.open_phase_t_s, self.open_phase_v * np.maximum(0.0, np.cos(self.omega_e_rad_s * t)), 0.0
        )
        return i_ref, dist


@dataclass
class GainScores:
    """Per candidate: J (A s + 0.1 V s), int|e| dt (A s), int|u| dt (V s)."""

    j: np.ndarray
    iae: np.ndarray
    effort: np.ndarray


def evaluate_gains(
    gains: np.ndarray,
    plant: AxisPlant,
    tick_s: float,
    *,
    discretisation: str = "explicit",
    scenario: OfflineScenario = OfflineScenario(),
    true_plant: AxisPlant | None = None,
) -> GainScores:
    """Simulate the STSMC with each row (gamma, beta) of ``gains`` ((N, 2)) on the offline model."""
    gains = np.atleast_2d(np.asarray(gains, dtype=float))
    n = gains.shape[0]
    cfg = StsmcConfig.default(plant, tick_s, discretisation=discretisation)
    params = StsmcParams.build(plant, tick_s, cfg, gamma=gains[:, 0], beta=gains[:, 1])
    truth = (true_plant or plant).discrete(tick_s)
    i_ref, dist = scenario.signals(tick_s)
    zeros = np.zeros(n)
    state = (zeros, zeros, zeros, zeros)
    i = zeros
    v_fb_applied = zeros
    iae = np.zeros(n)
    effort = np.zeros(n)
    ff = scenario.back_emf_v
    for k in range(i_ref.size):
        v, state = stsmc_step(np, state, i_ref[k], i, ff, scenario.v_limit_v, params)
        iae += np.abs(i_ref[k] - i)
        effort += np.abs(v)
        i = truth.a * i + truth.b_a_per_v * (v_fb_applied - dist[k])
        v_fb_applied = v - ff
    iae *= tick_s
    effort *= tick_s
    j = WEIGHT_ERROR * iae + WEIGHT_EFFORT * effort
    bad = ~np.isfinite(j)
    j[bad] = np.inf
    return GainScores(j=j, iae=iae, effort=effort)


def objective(
    plant: AxisPlant,
    tick_s: float,
    discretisation: str = "explicit",
    scenario: OfflineScenario = OfflineScenario(),
):
    """f((N, 2) gains) -> N values of J, for :func:`controllers.sade.sade`."""
    return lambda g: evaluate_gains(g, plant, tick_s, discretisation=discretisation, scenario=scenario).j


def tune(
    plant: AxisPlant,
    tick_s: float,
    discretisation: str = "explicit",
    *,
    pop: int = 30,
    generations: int = 50,
    seed: int = 0,
    scenario: OfflineScenario = OfflineScenario(),
    progress=None,
) -> dict:
    """One SADE run; returns a JSON-ready record with the tuned gains and their scores.
    ``progress(n)``, if given, is called with the number of candidates of every objective call."""
    bounds = st_gain_bounds(plant.l_h)
    f = objective(plant, tick_s, discretisation, scenario)
    if progress is not None:
        inner = f

        def f(g):
            progress(len(g))
            return inner(g)

    t0 = time.perf_counter()
    res = sade(f, bounds.as_list(), pop=pop, generations=generations, seed=seed)
    wall = time.perf_counter() - t0
    best = evaluate_gains(res.x[None, :], plant, tick_s, discretisation=discretisation, scenario=scenario)
    floor = evaluate_gains(
        np.array([[bounds.gamma_min, bounds.beta_min]]),
        plant,
        tick_s,
        discretisation=discretisation,
        scenario=scenario,
    )
    return {
        "tick_s": tick_s,
        "discretisation": discretisation,
        "gamma": float(res.x[0]),
        "beta": float(res.x[1]),
        "J": float(best.j[0]),
        "iae_a_s": float(best.iae[0]),
        "effort_v_s": float(best.effort[0]),
        "floor_J": float(floor.j[0]),
        "floor_iae_a_s": float(floor.iae[0]),
        "bounds": asdict(bounds),
        "pop": pop,
        "generations": generations,
        "seed": seed,
        "nfev": res.nfev,
        "wall_s": wall,
        "history": res.history,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="SADE tuning of the STSMC (gamma, beta) per sample time")
    parser.add_argument("--out", default=str(GAINS_FILE))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    plant = MotorNominal().axis("q")
    records = []
    for disc in ("explicit", "implicit"):
        for ts in TUNED_TS_S:
            rec = tune(plant, ts, disc, seed=args.seed)
            records.append(rec)
            print(
                f"{disc:8s} ts={ts:.0e} gamma={rec['gamma']:.0f} beta={rec['beta']:.3g} J={rec['J']:.4f} "
                f"iae={rec['iae_a_s']:.4f} (floor J={rec['floor_J']:.4f} iae={rec['floor_iae_a_s']:.4f}) "
                f"{rec['wall_s']:.1f} s",
                file=sys.stderr,
            )
    out = {
        "plant": {"r_ohm": plant.r_ohm, "l_h": plant.l_h},
        "scenario": asdict(OfflineScenario()),
        "weights": {"a": WEIGHT_ERROR, "b": WEIGHT_EFFORT},
        "gains": records,
    }
    with open(args.out, "w") as fh:
        json.dump(out, fh, indent=1)
        fh.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
