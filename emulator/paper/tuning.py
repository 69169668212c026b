"""`sbw-hil tune`: SADE on the STSMC gain objective of :mod:`controllers.tuning`, scipy's DE on the same
budget for comparison, the flatness of J over the stability box, and the tuned gains written where the
``sade-stsmc`` kind reads them.

The scenario gives the sample time (the current loop's period ``1 / [ecu] current_loop_hz``; the record's
``tick_s``), the STSMC discretisation (``[ecu] stsmc_discretisation``)
and the DC link (``[inverter] vdc``: the offline model's voltage limit is vdc / sqrt(3), the SVPWM linear
range); the plant is the ECU's nominal motor (the physics defaults), as in the bench.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

#: grid points per gain for the flatness survey of J over the stability box
FLATNESS_GRID = 9


def nominal_q_axis():
    from controllers.current_loops.plant_model import MotorNominal
    from emulator.physics.parameters import MotorParams

    m = MotorParams()
    return MotorNominal(r_ohm=m.R, ld_h=m.Ld, lq_h=m.Lq, psi_f_wb=m.psi_f, pole_pairs=m.pole_pairs).axis("q")


def scipy_de(
    f: Callable[[np.ndarray], np.ndarray], bounds, *, pop: int, generations: int, seed: int, progress=None
) -> dict[str, Any]:
    """scipy.optimize.differential_evolution (rand/1/bin... its default best1bin) on the same budget:
    ``pop`` individuals (popsize = pop / D), ``generations`` generations, no polishing, no early stop."""
    from scipy.optimize import differential_evolution

    d = len(bounds)
    history: list[float] = []
    nfev = [0]

    def fv(x_t):  # scipy's vectorised call: (D, S) -> (S,)
        x = np.atleast_2d(np.asarray(x_t).T)
        nfev[0] += len(x)
        if progress is not None:
            progress(len(x))
        return f(x)

    t0 = time.perf_counter()
    res = differential_evolution(
        fv,
        bounds,
        popsize=max(1, pop // d),
        maxiter=generations,
        polish=False,
        tol=0.0,
        atol=0.0,
        seed=seed,
        init="random",
        vectorized=True,
        updating="deferred",
        callback=lambda intermediate_result: history.append(float(intermediate_result.fun)),
    )
    return {
        "x": [float(v) for v in res.x],
        "fun": float(res.fun),
        "nfev": nfev[0],
        "history": history,
        "wall_s": time.perf_counter() - t0,
    }


def run_tuning(
    data: dict[str, Any], *, pop: int = 30, generations: int = 50, seed: int = 0, progress: bool = False
) -> dict[str, Any]:
    """The SADE run and the scipy DE comparison for a resolved scenario; a JSON-ready record."""
    from controllers.current_loops.stsmc import st_gain_bounds
    from controllers.tuning import OfflineScenario, evaluate_gains, objective, tune

    tick_s = 1.0 / float(data["ecu"]["current_loop_hz"])  # the law's sample period (CAN tick if single-rate)
    disc = data["ecu"]["stsmc_discretisation"]
    plant = nominal_q_axis()
    offline = replace(OfflineScenario(), v_limit_v=float(data["inverter"]["vdc"]) / math.sqrt(3.0))
    budget = pop * (generations + 1)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=2 * budget, unit="eval", desc="SADE, then scipy DE", leave=False)
    tick = (lambda n: bar.update(n)) if bar is not None else None
    sade_rec = tune(
        plant, tick_s, disc, pop=pop, generations=generations, seed=seed, scenario=offline, progress=tick
    )
    bounds = st_gain_bounds(plant.l_h)
    de = scipy_de(
        objective(plant, tick_s, disc, offline),
        bounds.as_list(),
        pop=pop,
        generations=generations,
        seed=seed,
        progress=tick,
    )
    if bar is not None:
        bar.close()
    de_scores = evaluate_gains(np.array([de["x"]]), plant, tick_s, discretisation=disc, scenario=offline)
    de.update(iae_a_s=float(de_scores.iae[0]), effort_v_s=float(de_scores.effort[0]))
    flat = flatness(plant, tick_s, disc, offline, bounds)
    sade_rec["gains"] = {"gamma": sade_rec["gamma"], "beta": sade_rec["beta"]}
    de["gains"] = {"gamma": de["x"][0], "beta": de["x"][1]}
    de["J"] = de["fun"]
    return {
        "objective": "open-loop current-loop model (controllers/tuning.py)",
        "bounds": {"gamma": [bounds.gamma_min, bounds.gamma_max], "beta": [bounds.beta_min, bounds.beta_max]},
        "scenario": data["name"],
        "tick_s": tick_s,
        "discretisation": disc,
        "offline_scenario": asdict(offline),
        "budget_evaluations": budget,
        "sade": sade_rec,
        "scipy_de": de,
        "flatness": flat,
    }


def flatness(plant, tick_s: float, disc: str, offline, bounds) -> dict[str, Any]:
    """J, int|e| and int|u| over a FLATNESS_GRID x FLATNESS_GRID grid of the whole stability box."""
    from controllers.tuning import evaluate_gains

    g = np.linspace(bounds.gamma_min, bounds.gamma_max, FLATNESS_GRID)
    b = np.linspace(bounds.beta_min, bounds.beta_max, FLATNESS_GRID)
    grid = np.array([(x, y) for x in g for y in b])
    scores = evaluate_gains(grid, plant, tick_s, discretisation=disc, scenario=offline)
    finite = np.isfinite(scores.j)
    return {
        "grid": FLATNESS_GRID,
        "J_min": float(np.min(scores.j[finite])),
        "J_max": float(np.max(scores.j[finite])),
        "iae_min_a_s": float(np.min(scores.iae[finite])),
        "iae_max_a_s": float(np.max(scores.iae[finite])),
        "effort_min_v_s": float(np.min(scores.effort[finite])),
        "effort_max_v_s": float(np.max(scores.effort[finite])),
        "unstable_points": int(np.sum(~finite)),
    }


def write_gains(record: dict[str, Any], path: Path) -> None:
    """The open-loop record's tuned entry into a gains file (see :func:`write_gains_entry`)."""
    entry = dict(record["sade"])
    entry.pop("gains", None)  # the gains file keeps its flat gamma / beta
    entry["scenario"] = record["offline_scenario"]
    write_gains_entry(entry, path)


def write_gains_entry(entry: dict[str, Any], path: Path) -> None:
    """Insert (or replace) the entry for (tick_s, discretisation) in a gains file of the
    controllers/data/sade_stsmc_gains.json format (``gamma``, ``beta`` read by the sade-stsmc law); the
    other entries stay."""
    doc: dict[str, Any] = {"gains": []}
    if path.exists():
        doc = json.loads(path.read_text(encoding="utf-8"))
    doc["gains"] = [
        e
        for e in doc.get("gains", [])
        if not (math.isclose(e["tick_s"], entry["tick_s"]) and e["discretisation"] == entry["discretisation"])
    ]
    doc["gains"].append(entry)
    doc["gains"].sort(key=lambda e: (e["discretisation"], e["tick_s"]))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")


def convergence_figure(record: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.2))
    ax.plot(
        np.arange(1, len(record["sade"]["history"]) + 1), record["sade"]["history"], label="SADE (SaDE 2005)"
    )
    ax.plot(
        np.arange(1, len(record["scipy_de"]["history"]) + 1),
        record["scipy_de"]["history"],
        label="scipy differential_evolution",
        ls="--",
    )
    ax.set(
        xlabel="generation",
        ylabel="best J = int(|e| + 0.1 |u|) dt",
        title=f"STSMC gain tuning, ts {record['tick_s'] * 1e3:g} ms, {record['discretisation']}",
    )
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)


def tuning_lines(record: dict[str, Any], figure: str | None = None) -> list[str]:
    s, d, f = record["sade"], record["scipy_de"], record["flatness"]
    spread = 100 * (f["J_max"] - f["J_min"]) / f["J_min"]
    effort_share = 100 * 0.1 * s["effort_v_s"] / s["J"]
    if spread < 10:
        verdict = (
            "J is nearly flat in (gamma, beta): the effort every stabilising law must spend to hold ~20 A "
            "through the winding resistance dominates it, so the 'optimal' gains follow the small int|e| part "
            "and SADE's optimum is not meaningfully better than any stable choice."
        )
    else:
        verdict = (
            "J is not flat over the whole box here: large gains make the law chatter at this sample rate and "
            "int|e| grows, so the optimum sits near the small-gain corner; near that corner the effort part "
            f"dominates ({effort_share:.0f} % of J) and J changes little, so SADE and scipy DE land on "
            "practically the same gains."
        )
    lines = [
        f"Objective J = int(|e| + 0.1 |u|) dt on the offline current-loop model of `controllers/tuning.py` "
        f"(ts {record['tick_s'] * 1e3:g} ms, {record['discretisation']} STSMC, voltage limit "
        f"{record['offline_scenario']['v_limit_v']:.1f} V), budget {record['budget_evaluations']} evaluations each.",
        "",
        "| tuner | gamma | beta | J | int abs(e) dt (A s) | int abs(u) dt (V s) | evaluations | wall (s) |",
        "|---|---|---|---|---|---|---|---|",
        f"| SADE | {s['gamma']:.0f} | {s['beta']:.4g} | {s['J']:.6f} | {s['iae_a_s']:.5f} | {s['effort_v_s']:.4f} | "
        f"{s['nfev']} | {s['wall_s']:.2f} |",
        f"| scipy DE | {d['x'][0]:.0f} | {d['x'][1]:.4g} | {d['fun']:.6f} | {d['iae_a_s']:.5f} | "
        f"{d['effort_v_s']:.4f} | {d['nfev']} | {d['wall_s']:.2f} |",
        f"| floor: the smallest stable gains (no tuning) | {s['bounds']['gamma_min']:.0f} | "
        f"{s['bounds']['beta_min']:.4g} | {s['floor_J']:.6f} | {s['floor_iae_a_s']:.5f} | "
        f"{(s['floor_J'] - s['floor_iae_a_s']) / 0.1:.4f} | 1 | n/a (one evaluation) |",
        "",
        f"Flatness: over a {f['grid']} x {f['grid']} grid of the whole stability box J ranges "
        f"{f['J_min']:.5f}..{f['J_max']:.5f} ({spread:.1f} % of its minimum) and int|e| "
        f"{f['iae_min_a_s']:.5f}..{f['iae_max_a_s']:.5f} A s; at the SADE optimum the effort term 0.1 int|u| is "
        f"{effort_share:.0f} % of J. " + verdict,
    ]
    if f["unstable_points"]:
        lines.append(f"{f['unstable_points']} grid points diverged (J infinite).")
    if figure:
        lines += ["", f"![SADE vs scipy DE convergence]({figure})"]
    return lines
