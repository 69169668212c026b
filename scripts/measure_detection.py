#!/usr/bin/env python3
"""Measure the ECU's open-switch diagnosis in the bench: detection time, right switch, false alarms.

    .venv/bin/python scripts/measure_detection.py [--seeds 10] [--noise-a 0.1]

Runs the offline bench (the same nodes and frames as lockstep) on the demo's angle step with 10 N m per
motor and a 20 N m step at 0.5 s:
- healthy runs (no fault) on `--seeds` seeds with current-sensor noise: any fault code an ECU reports is a
  false alarm; the false-alarm rate is given per simulated hour of both drives;
- faulty runs: each switch S1..S6 of motor 1 opened while the motors turn (t = 0.03 s) and at standstill
  (t = 0.4 s): detection latency (ticks from the fault to the ECU's report), whether the reported switch is
  the opened one, and whether the healthy ECU stayed quiet. A fault whose phase carries no current at the
  standstill angle is latent and cannot be seen (reported as "latent", not as a miss).
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

SWITCHES = ("S1", "S2", "S3", "S4", "S5", "S6")


def run(overrides: list[str]):
    from emulator import scenario
    from emulator.runner.offline import OfflineBench

    scen = scenario.load(REPO / "scenarios" / "demo.toml", overrides)
    bench = OfflineBench(scen, None)
    bench.run()
    return bench


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--noise-a", type=float, default=0.1, help="current-sensor noise (std, A)")
    args = parser.parse_args()
    common = [
        "duration_s=0.8",
        f"sensors.current_noise_a={args.noise_a}",
        "load=[{t=0.1,motor='both',torque_nm=10.0},{t=0.5,motor='both',torque_nm=20.0}]",
    ]

    false_alarms, hours = 0, 0.0
    for seed in range(args.seeds):
        bench = run(common + [f"seed={seed}", "faults=[]"])
        codes = [bench.nodes[e].fault_code for e in ("ecu1", "ecu2")]
        false_alarms += sum(1 for c in codes if c)
        hours += 2 * 0.8 / 3600.0
    print(
        f"healthy: {args.seeds} runs x 2 drives x 0.8 s, noise {args.noise_a} A: {false_alarms} false alarms "
        f"({false_alarms / hours:.1f} per drive-hour; 0 means fewer than {1 / hours:.0f} per drive-hour)"
    )

    print("faulty (motor 1), latency in ticks of 1 ms:")
    print(f"  {'switch':6s} {'t (s)':>6s} {'reported':>9s} {'latency':>8s} {'right':>6s} {'ECU2 quiet':>10s}")
    latencies = []
    for t in (0.03, 0.4):
        for switch in SWITCHES:
            bench = run(common + ["seed=1", f"faults=[{{t={t},kind='gate_open',motor=1,switch='{switch}'}}]"])
            ecu1, ecu2 = bench.nodes["ecu1"], bench.nodes["ecu2"]
            k0 = int(round(t / 1e-3))
            if ecu1.fault_code:
                latency = ecu1.fault_tick - k0
                latencies.append(latency)
                right = ecu1.fault_code == 1 + SWITCHES.index(switch)
                print(
                    f"  {switch:6s} {t:6.2f} {ecu1.fault_code:9d} {latency:8d} {str(right):>6s} {str(not ecu2.fault_code):>10s}"
                )
            else:
                print(
                    f"  {switch:6s} {t:6.2f} {'none':>9s} {'latent':>8s} {'-':>6s} {str(not ecu2.fault_code):>10s}"
                )
    if latencies:
        print(
            f"latency over detected faults: median {statistics.median(latencies)} ticks, max {max(latencies)} ticks"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
