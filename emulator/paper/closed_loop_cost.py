"""The cost of one closed-loop tuning run (`sbw-hil tune`): one offline bench run of a candidate's gains,
its J terms from the run's trace.csv and metrics (definitions: :mod:`emulator.paper.closed_loop_tuning`)."""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Weights:
    """The cost weights: effort per V s, surge per A, chatter per A (the error term has weight 1 per A s)."""

    effort: float = 0.1
    surge: float = 0.01
    chatter: float = 0.1


@dataclass(frozen=True)
class RunJob:
    scenario: str
    overrides: tuple[str, ...]
    seed: int
    gamma: float
    beta: float
    duration_s: float | None  #: None: the scenario's own duration
    weights: Weights


def _load(job: RunJob):
    from emulator import scenario
    from emulator.campaign.seeding import seed_overrides

    sets = [*job.overrides, 'controller="sade-stsmc"', f"ecu.stsmc_gamma={job.gamma!r}"]
    sets.append(f"ecu.stsmc_beta={job.beta!r}")
    if job.duration_s is not None:
        sets.append(f"duration_s={job.duration_s!r}")
    base = scenario.load(Path(job.scenario), sets)
    return scenario.load(Path(job.scenario), sets + seed_overrides(job.seed, base.data))


def run_cost(job: RunJob) -> dict[str, Any]:
    """One offline run of a candidate: its cost terms, J, and the Table 4/5 cells of its fault event."""
    from emulator import metrics
    from emulator.physics.parameters import MotorParams
    from emulator.runner.offline import OfflineBench

    scen = _load(job)
    with tempfile.TemporaryDirectory(prefix="sbw-tune-") as tmp:
        bench = OfflineBench(scen, Path(tmp))
        bench.run()
        trace = metrics.read_trace(Path(tmp) / "trace.csv")
    computed = metrics.compute(trace, scen.data)
    nominal = MotorParams()
    dt = scen.tick_s
    error = effort = 0.0
    for m in (1, 2):
        iq, id_ = trace[f"m{m}_iq"], trace[f"m{m}_id"]
        omega_e = trace[f"m{m}_omega_m"] * nominal.pole_pairs
        v_fb = trace[f"m{m}_vq"] - (nominal.R * iq + omega_e * (nominal.Ld * id_ + nominal.psi_f))
        error += float(np.sum(np.abs(trace[f"m{m}_iq_ref"] - iq)) * dt)
        effort += float(np.sum(np.abs(v_fb)) * dt)
    faults = [ev for ev in computed["events"] if ev["kind"] == "fault" and "normal" in ev]
    surge = chatter = 0.0
    cells: dict[str, float | None] = {}
    if faults:
        ev = faults[0]
        surge = (ev["normal"]["surge_irms"] or 0.0) + max(0.0, ev["faulty"]["surge_irms"] or 0.0)
        chatter = ev["normal"]["chatter_a"] or 0.0
        for role in ("normal", "faulty"):
            cells[f"{role}_settling_s"] = ev[role]["settling_time"]
            cells[f"{role}_peak_a"] = ev[role]["peak_irms"]
    w = job.weights
    j = error + w.effort * effort + w.surge * surge + w.chatter * chatter
    return {
        "scenario": scen.name,
        "seed": job.seed,
        "error_a_s": error,
        "effort_v_s": effort,
        "surge_a": surge,
        "chatter_a": chatter,
        "J": j if math.isfinite(j) else math.inf,
        "complete": bench.plant.end_reason is None,
        "cells": cells,
    }
