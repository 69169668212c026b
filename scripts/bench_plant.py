#!/usr/bin/env python
"""Simulated seconds per wall second of the two-motor plant (50 us substeps, 1 ms ticks through
``Plant.step`` with its input checks), averaged and switch-level models, median of 5 runs.

Usage: .venv/bin/python scripts/bench_plant.py [--sim-s 1.0] [--repeats 5] [--reference]
``--reference`` also times the pure-Python kernels (same code, not compiled) on a shorter run.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time

from emulator.physics import kernels as default_kernels
from emulator.physics._jit import is_compiled, reference_kernels
from emulator.physics.parameters import PlantParams
from emulator.physics.plant import Plant

SQRT3 = math.sqrt(3.0)


def _duties(vdc, theta_e, vq):
    va, vb = -math.sin(theta_e) * vq, math.cos(theta_e) * vq
    return (
        0.5 + va / vdc,
        0.5 + (-0.5 * va + 0.5 * SQRT3 * vb) / vdc,
        0.5 + (-0.5 * va - 0.5 * SQRT3 * vb) / vdc,
    )


def run_once(model: str, sim_s: float, kernels=None) -> float:
    """Wall seconds for sim_s simulated seconds (a voltage-driven run with a load step and an S1 fault)."""
    params = PlantParams(model=model, substep_s=50e-6)
    plant = Plant(params, 0, kernels=kernels)
    tick = 1e-3
    p = params.motor1.pole_pairs
    vdc = params.inverter.vdc
    plant.step((0.5,) * 3, True, (0.5,) * 3, True, 0.0, 0.0, tick)  # warm-up (JIT cache load)
    n = int(round(sim_s / tick))
    start = time.perf_counter()
    for k in range(n):
        vq = 40.0 if k < n // 2 else -20.0
        d1 = _duties(vdc, p * plant.motor_angle(1), vq)
        d2 = _duties(vdc, p * plant.motor_angle(2), vq)
        ext = 10.0 if k > n // 4 else 0.0
        if k == 3 * n // 4:
            plant.set_gate_open(1, 0b000001)
        plant.step(d1, True, d2, True, ext, ext, tick)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-s", type=float, default=1.0, help="simulated seconds per run (averaged)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--reference", action="store_true", help="also time the pure-Python kernels")
    args = parser.parse_args()
    print(
        f"kernels compiled with numba: {is_compiled(default_kernels)}; load average before: "
        f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} cores (other processes slow the figures down)"
    )
    cases = [("averaged", args.sim_s, None), ("switching", args.sim_s / 5, None)]
    if args.reference:
        cases += [("averaged [pure Python]", args.sim_s / 20, reference_kernels())]
    for name, sim_s, kernels in cases:
        model = name.split()[0]
        walls = [run_once(model, sim_s, kernels) for _ in range(args.repeats)]
        wall = statistics.median(walls)
        print(
            f"{name:24s} {sim_s:6.3f} s simulated, median wall {wall:8.4f} s over {args.repeats} runs: "
            f"{sim_s / wall:8.2f} x real time"
        )


if __name__ == "__main__":
    main()
