"""`sbw-hil tune` on closed-loop fault runs: SADE and scipy DE over the super-twisting gains of the
``sade-stsmc`` current law, each candidate judged by offline bench runs of the paper's fault experiments.

A candidate (gamma A^0.5/s, beta A/s^2) runs every given scenario (e3 and e4 by default) for every tuning
seed (`emulator.campaign.seeding`: current noise, quantisation, +-3 % motor spread) on the offline bench
(the same nodes, frames and tick order as lockstep), with ``controller = "sade-stsmc"`` and the gains set
through ``[ecu] stsmc_gamma`` / ``stsmc_beta``. Its cost is the mean over those runs of

    J = int |iq* - iq| dt  +  w_effort * int |v_fb| dt  +  w_surge * surge  +  w_chatter * chatter

summed over both motors where a term has one per motor, from the run's trace.csv and its metrics:
* ``int |iq* - iq| dt`` (A s): the q-current tracking error the paper's eq. 29 weighs with a = 1;
* effort (V s): ``v_fb = vq - (R iq + w_e (Ld id + psi_f))`` with the ECU's nominal motor: the part of the q
  voltage beyond the resistive and back-EMF terms (the super-twisting term and alpha e, times L), so the
  back-EMF feed-forward that every law spends alike is not counted (it was 59 % of the open-loop J);
* surge (A): the fault event's ``surge_irms`` of the normal motor plus the positive part of the faulty one's;
* chatter (A): the fault event's ``chatter_a`` (the normal motor's iq about its 11-row moving mean over the
  run's last 0.5 s).
SaDE's learning period is a third of the generations (it updates its strategy probabilities three times
within the run). The box is :func:`controllers.current_loops.stsmc.st_gain_bounds` with the disturbance
bound scaled to this bench's link (5 % of the SVPWM linear range vdc / sqrt 3, at 150 rad/s electrical),
not the 48 V one of the open-loop objective.
The report gives the optimum and where it lies in the box, J of SADE, scipy DE, the stsmc kind's own gains
and the open-loop SADE gains on held-out seeds, and Tables 4 and 5 cells of STSMC vs SADE-STSMC with the
tuned gains over the held-out seeds (differ = means apart by more than 2 sigma of the larger seed spread).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from emulator.paper.closed_loop_cost import RunJob, Weights, run_cost

GAIN_NAMES = ("gamma", "beta")
#: the disturbance bound of the box: this share of the SVPWM linear range, at this electrical rate
DISTURBANCE_SHARE = 0.05
DISTURBANCE_RATE_RAD_S = 150.0
#: a gain is "inside" its box when at least this share of the range from either end
INSIDE_MARGIN = 0.01


@dataclass(frozen=True)
class ClosedLoopSetup:
    """What a candidate runs: scenario files, tuning seeds, held-out seeds, run length (s), overrides."""

    scenarios: tuple[str, ...]
    seeds: tuple[int, ...] = (1, 2, 3)
    held_out_seeds: tuple[int, ...] = (11, 12, 13, 14, 15)
    duration_s: float = 1.0
    overrides: tuple[str, ...] = ()
    weights: Weights = field(default_factory=Weights)


def bench_gain_bounds(vdc_v: float, l_h: float):
    """The (gamma, beta) box for a link of ``vdc_v``: st_gain_bounds with the disturbance bound scaled."""
    from controllers.current_loops.stsmc import DisturbanceBound, st_gain_bounds

    bound = DisturbanceBound(
        amplitude_v=DISTURBANCE_SHARE * vdc_v / math.sqrt(3.0), rate_rad_s=DISTURBANCE_RATE_RAD_S
    )
    return st_gain_bounds(l_h, bound)


class CandidateEvaluator:
    """f((N, 2) gains) -> N costs, every (candidate, scenario, seed) run in a process pool."""

    def __init__(self, setup: ClosedLoopSetup, pool: ProcessPoolExecutor, progress=None) -> None:
        self.setup = setup
        self.pool = pool
        self.progress = progress
        self.evaluations: list[dict[str, Any]] = []  #: every candidate's gains and J, in order

    def jobs(self, gamma: float, beta: float, seeds: Sequence[int], duration_s: float | None) -> list[RunJob]:
        s = self.setup
        return [
            RunJob(path, s.overrides, seed, gamma, beta, duration_s, s.weights)
            for path in s.scenarios
            for seed in seeds
        ]

    def runs(self, gains: np.ndarray, seeds: Sequence[int], duration_s: float | None) -> list[list[dict]]:
        """Every run of every candidate (rows of ``gains``), grouped per candidate."""
        per = len(self.setup.scenarios) * len(seeds)
        jobs = [job for g, b in gains for job in self.jobs(float(g), float(b), seeds, duration_s)]
        results = []
        for result in self.pool.map(run_cost, jobs):
            results.append(result)
            if self.progress is not None:
                self.progress(1)
        return [results[i * per : (i + 1) * per] for i in range(len(gains))]

    def __call__(self, gains: np.ndarray) -> np.ndarray:
        gains = np.atleast_2d(np.asarray(gains, dtype=float))
        costs = []
        for (g, b), runs in zip(gains, self.runs(gains, self.setup.seeds, self.setup.duration_s)):
            j = float(np.mean([r["J"] for r in runs])) if all(r["complete"] for r in runs) else math.inf
            costs.append(j)
            self.evaluations.append(
                {"gamma": float(g), "beta": float(b), "J": j if math.isfinite(j) else None}
            )
        return np.array(costs)


def position_in_box(value: float, lo: float, hi: float) -> float:
    """Where ``value`` lies in [lo, hi]: 0 at lo, 1 at hi."""
    return (value - lo) / (hi - lo)


def held_out(evaluator: CandidateEvaluator, named: dict[str, tuple[float, float]]) -> dict[str, Any]:
    """J of each named gain pair on the held-out seeds (tuning run length), mean and seed spread."""
    seeds = evaluator.setup.held_out_seeds
    names = list(named)
    runs = evaluator.runs(np.array([named[n] for n in names]), seeds, evaluator.setup.duration_s)
    out = {}
    for name, rs in zip(names, runs):
        js = [r["J"] if r["complete"] else math.inf for r in rs]  # a run that ended early is no good run
        finite = all(math.isfinite(j) for j in js)
        out[name] = {
            "J": float(np.mean(js)) if finite else None,
            "J_std": float(np.std(js)) if finite else None,
            "runs": len(js),
            "incomplete_runs": sum(not r["complete"] for r in rs),
        }
    return out


def table_cells(evaluator: CandidateEvaluator, tuned: tuple[float, float], floor: tuple[float, float]):
    """Tables 4/5 cells (full-length runs, held-out seeds) of STSMC (its own gains) and SADE-STSMC (tuned)."""
    seeds = evaluator.setup.held_out_seeds
    runs = evaluator.runs(np.array([floor, tuned]), seeds, None)
    rows = []
    for scen_index in range(len(evaluator.setup.scenarios)):
        span = slice(scen_index * len(seeds), (scen_index + 1) * len(seeds))
        stsmc, sade = runs[0][span], runs[1][span]
        for cell in ("normal_settling_s", "normal_peak_a", "faulty_settling_s", "faulty_peak_a"):
            a = [r["cells"].get(cell) if r["complete"] else None for r in stsmc]
            b = [r["cells"].get(cell) if r["complete"] else None for r in sade]
            row: dict[str, Any] = {"scenario": stsmc[0]["scenario"], "cell": cell}
            if any(v is None for v in a + b):
                row.update(stsmc=None, sade_stsmc=None, differs=None)
            else:
                ma, sa, mb, sb = float(np.mean(a)), float(np.std(a)), float(np.mean(b)), float(np.std(b))
                row.update(
                    stsmc=[ma, sa], sade_stsmc=[mb, sb], differs=bool(abs(ma - mb) > 2.0 * max(sa, sb))
                )
            rows.append(row)
    return rows


def run_closed_loop_tuning(
    setup: ClosedLoopSetup,
    *,
    pop: int,
    generations: int,
    seed: int,
    jobs: int,
    progress: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """SADE, then scipy DE on the same budget, then the held-out comparison and the table cells."""
    import multiprocessing

    from emulator import scenario
    from emulator.paper.tuning import nominal_q_axis

    first = scenario.load(Path(setup.scenarios[0]), list(setup.overrides))
    bounds = bench_gain_bounds(first.plant.inverter.vdc, nominal_q_axis().l_h)
    learning_period = max(1, generations // 3)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("fork")) as pool:
        evaluator = CandidateEvaluator(setup, pool, progress)
        res, sade_wall, sade_evals, de = _tuners(
            evaluator, bounds.as_list(), pop, generations, seed, learning_period
        )
        named = {
            "sade": (float(res.x[0]), float(res.x[1])),
            "scipy_de": (float(de["x"][0]), float(de["x"][1])),
            **_reference_gains(first),
        }
        held = held_out(evaluator, named)
        cells = table_cells(evaluator, named["sade"], named["untuned"])
    record = _setup_record(setup, first, pop, generations, learning_period)
    record["bounds"] = {
        "gamma": [bounds.gamma_min, bounds.gamma_max],
        "beta": [bounds.beta_min, bounds.beta_max],
    }
    record.update(_tuner_entries(record["bounds"], named, held, res, sade_wall, sade_evals, de))
    record["tables"] = cells
    record["wall_s"] = time.perf_counter() - t0
    return record


def _tuner_entries(bounds, named, held, res, sade_wall: float, sade_evals: list, de: dict) -> dict[str, Any]:
    """The "sade", "scipy_de", "untuned" and "open_loop_sade" objects of tune.json."""
    positions = {n: position_in_box(named["sade"][i], *bounds[n]) for i, n in enumerate(GAIN_NAMES)}

    def entry(name: str, j: float | None, **extra) -> dict[str, Any]:
        gains = dict(zip(GAIN_NAMES, named[name]))
        return {
            "gains": gains,
            "J": j if j is not None and math.isfinite(j) else None,  # None: every run ended early
            "J_held_out": held[name]["J"],
            "J_held_out_std": held[name]["J_std"],
            "held_out_incomplete_runs": held[name]["incomplete_runs"],
            **extra,
        }

    inside = all(INSIDE_MARGIN <= p <= 1.0 - INSIDE_MARGIN for p in positions.values())
    own = "the stsmc kind's own gains (the floor of its 2 V bound); J = held out"
    stored = "the gains the open-loop objective stored (the sade-stsmc default); J = held out"
    return {
        "sade": entry(
            "sade",
            float(res.fun),
            history=res.history,
            nfev=res.nfev,
            wall_s=sade_wall,
            evaluations=sade_evals,
            position_in_box=positions,
            inside_bounds=inside,
        ),
        "scipy_de": entry(
            "scipy_de", float(de["fun"]), history=de["history"], nfev=de["nfev"], wall_s=de["wall_s"]
        ),
        "untuned": entry("untuned", held["untuned"]["J"], note=own),
        "open_loop_sade": entry("open_loop_sade", held["open_loop_sade"]["J"], note=stored),
    }


def _tuners(evaluator: CandidateEvaluator, box, pop: int, generations: int, seed: int, learning_period: int):
    """(SADE result, its wall time s, its evaluations, scipy DE record) on the same budget."""
    from controllers.sade import sade
    from emulator.paper.tuning import scipy_de

    t_sade = time.perf_counter()
    res = sade(evaluator, box, pop=pop, generations=generations, seed=seed, learning_period=learning_period)
    sade_wall = time.perf_counter() - t_sade
    sade_evals = list(evaluator.evaluations)
    evaluator.evaluations.clear()
    return res, sade_wall, sade_evals, scipy_de(evaluator, box, pop=pop, generations=generations, seed=seed)


def _reference_gains(first) -> dict[str, tuple[float, float]]:
    """The gains the bench runs without tuning: the stsmc kind's (the floor of its own 2 V bound) and the
    open-loop SADE gains the sade-stsmc kind reads from the gains file."""
    from controllers.current_loops.sade_gains import load_sade_gains
    from controllers.current_loops.stsmc import st_gain_bounds
    from emulator.paper.tuning import nominal_q_axis

    kind_default = st_gain_bounds(nominal_q_axis().l_h)
    open_loop = load_sade_gains(first.io_s, first.ecu.stsmc_discretisation)
    return {
        "untuned": (kind_default.gamma_min, kind_default.beta_min),
        "open_loop_sade": (float(open_loop["gamma"]), float(open_loop["beta"])),
    }


def _setup_record(setup: ClosedLoopSetup, first, pop: int, generations: int, learning_period: int) -> dict:
    """The part of tune.json that says what was run (scenarios, seeds, weights, budget)."""
    return {
        "objective": "closed-loop offline bench runs (emulator/paper/closed_loop_tuning.py)",
        "scenarios": list(setup.scenarios),
        "overrides": list(setup.overrides),
        "current_loop_hz": 1.0 / first.io_s,
        "tick_s": first.tick_s,
        "discretisation": first.ecu.stsmc_discretisation,
        "seeds": list(setup.seeds),
        "held_out_seeds": list(setup.held_out_seeds),
        "duration_s": setup.duration_s,
        "weights": asdict(setup.weights),
        "disturbance_bound": {
            "share_of_linear_range": DISTURBANCE_SHARE,
            "rate_rad_s": DISTURBANCE_RATE_RAD_S,
        },
        "budget_evaluations": pop * (generations + 1),
        "pop": pop,
        "generations": generations,
        "learning_period": learning_period,
    }
