#!/usr/bin/env python3
"""Microseconds per call of each current law and of the whole FOC tick, the fuzzy gain lookup and
the mean-deviation coupling (when controllers.coupling exists), and the wall time of a SADE run
(30 x 50) on the offline current-loop objective; the ECU's whole io sample (FOC + law + detector in one
kernel call), compiled and pure Python. Thread CPU time, median of 5 repeats.

Usage: .venv/bin/python scripts/bench_controllers.py [--ts 1e-3]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

from controllers.current_loops import MotorNominal, make_current_loop
from controllers.foc import FocConfig, FocCurrentControl

REPEATS = 5
CALLS = 20000
#: per-tick budgets (us per call) of the ECU's 1 ms tick, checked here rather than in the unit tests
PER_TICK_BUDGET_US = 20.0
FUZZY_LOOKUP_BUDGET_US = 10.0


def _verdict(us: float, budget_us: float) -> str:
    return f"within the {budget_us:g} us budget" if us <= budget_us else f"OVER the {budget_us:g} us budget"


def per_call_us(fn, calls: int = CALLS) -> float:
    runs = []
    for _ in range(REPEATS):
        t0 = time.thread_time()  # CPU time of this thread: on a shared, loaded machine what a call costs
        for k in range(calls):
            fn(k)
        runs.append((time.thread_time() - t0) / calls * 1e6)
    return statistics.median(runs)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ts", type=float, default=1e-3)
    args = parser.parse_args(argv)
    ts = args.ts
    motor = MotorNominal()
    print(f"ts = {ts:g} s, median of {REPEATS} x {CALLS} calls")
    for kind, disc in (
        ("pi", "explicit"),
        ("hinf", "explicit"),
        ("stsmc", "explicit"),
        ("stsmc", "implicit"),
        ("sade-stsmc", "implicit"),
    ):
        loop = make_current_loop(kind, "q", motor, ts, stsmc_discretisation=disc)
        us = per_call_us(lambda k: loop.step(5.0 + (k % 7) * 0.1, 4.9, 3.0, 27.7))
        foc = FocCurrentControl(FocConfig(kind, motor, ts, vdc_v=150.0, stsmc_discretisation=disc))
        us_foc = per_call_us(lambda k: foc.step(3.0, -1.0, -2.0, 0.001 * k, 150.0, 5.0))
        print(f"law {kind:10s} {disc:8s}: {us:6.2f} us/call   whole FOC tick: {us_foc:6.2f} us/call")
    from controllers.coupling import fuzzy_gains
    from controllers.fuzzy import default_gain_table

    print(
        f"fuzzy_gains(e, de), exact Mamdani: {per_call_us(lambda k: fuzzy_gains((k % 61) / 10.0 - 3.0, 1.3)):6.2f} us/call"
    )
    table = default_gain_table()
    us = per_call_us(lambda k: table.gains((k % 61) / 10.0 - 3.0 + 0.013, 1.3))
    print(
        f"fuzzy gain lookup (61x61 table, bilinear, the per-tick path): {us:6.2f} us/call "
        f"({_verdict(us, FUZZY_LOOKUP_BUDGET_US)})"
    )
    from controllers.coupling import CouplingConfig, MeanDeviationCoupling

    coupling = MeanDeviationCoupling(CouplingConfig(kind="fuzzy-pid", tick_s=ts))
    us = per_call_us(lambda k: coupling.step(10.0, 9.5 + 0.01 * (k % 5), True))
    print(f"MeanDeviationCoupling(fuzzy-pid).step: {us:6.2f} us/call ({_verdict(us, PER_TICK_BUDGET_US)})")
    from controllers.diagnosis import OpenSwitchDetector

    detector = OpenSwitchDetector(motor, ts)

    def detect(k: int) -> None:
        theta = (0.1 * k) % (2 * math.pi)
        va, vb = 0.5 + 0.2 * math.cos(theta + 1.6), 0.5 + 0.2 * math.cos(theta + 1.6 - 2.0944)
        detector.step(
            10 * math.cos(theta),
            10 * math.cos(theta - 2.0944),
            10 * math.cos(theta + 2.0944),
            theta,
            100.0,
            150.0,
            (va, vb, 1.5 - va - vb),
            True,
        )

    us = per_call_us(detect)
    print(f"OpenSwitchDetector.step: {us:6.2f} us/call ({_verdict(us, PER_TICK_BUDGET_US)})")
    io_sample_us(motor, ts)
    from controllers.tuning import tune

    walls = []
    for seed in range(3):
        rec = tune(motor.axis("q"), ts, "implicit", pop=30, generations=50, seed=seed)
        walls.append(rec["wall_s"])
    print(
        f"SADE 30 x 50 ({rec['nfev']} evaluations) on the offline objective at ts={ts:g}: "
        f"median {statistics.median(walls):.2f} s wall over 3 seeds"
    )
    return 0


def io_sample_us(motor, ts: float) -> None:
    """The ECU's whole io sample (FOC, law, SVPWM, detector: one controllers.io_kernel.ecu_io_sample
    call, as the ECU makes it), compiled and as the pure-Python reference (what runs without numba).
    The inputs are precomputed: the figure is the call alone."""
    from controllers import io_kernel
    from controllers._jit import is_compiled, reference_io_kernel
    from controllers.diagnosis import OpenSwitchDetector

    inputs = []
    for k in range(64):
        theta = (0.1 * k) % (2 * math.pi)
        ia, ib = 10 * math.cos(theta), 10 * math.cos(theta - 2.0944)
        inputs.append((ia, ib, -ia - ib, theta, 100.0, 5.0, 150.0, True, True))
    compiled = "compiled" if is_compiled(io_kernel) else "pure Python (numba absent or SBW_PHYSICS_JIT=0)"
    for label, kernels in ((compiled, io_kernel), ("pure Python reference", reference_io_kernel())):
        for kind in ("pi", "hinf", "stsmc", "sade-stsmc"):
            foc = FocCurrentControl(FocConfig(kind, motor, ts, vdc_v=150.0), kernels=kernels)
            sample = foc.io_sample_function(OpenSwitchDetector(motor, ts, kernels=kernels))
            us = per_call_us(lambda k: sample(*inputs[k & 63]))
            print(f"ECU io sample ({kind:10s}, detector on), {label}: {us:6.2f} us/call")


if __name__ == "__main__":
    raise SystemExit(main())
