#!/usr/bin/env python3
"""Benchmark of the campaign runner: a 20-run campaign on a local Dask cluster of 2 workers vs 1.

    .venv/bin/python scripts/bench_campaign.py [--repeats 3] [--duration-s 2.0] [--mode offline]

The campaign: the paper's early-fault scenario (scenarios/paper/e3_fault_early.toml) with the 4 current
loops x 5 fault times = 20 runs of --duration-s simulated seconds each. Each measurement is the whole
`sbw-hil campaign` process (python start-up, the local cluster's start-up, every run, the results
table), timed from outside, into a fresh DIR, with --workers 1 and --workers 2 alternately. Prints the
median wall time per worker count, their ratio, and the 1-minute load average before and after (the
machine is shared: the ratio means something only when the load is low).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

CAMPAIGN = """name = "bench_campaign"
base = "{base}"
mode = "{mode}"
seeds = [1]
[set]
duration_s = {duration_s}
[grid]
controller = ["pi", "stsmc", "hinf", "sade-stsmc"]
"faults.0.t" = [0.15, 0.3, 0.45, 0.6, 0.75]
"""


#: the campaign process (the Dask client and the local cluster's parent) runs with single-threaded BLAS, as
#: dask's nanny runs every worker (distributed.nanny.pre-spawn-environ): with 1 worker, a multi-threaded
#: BLAS in the parent would borrow the second core and flatter the 1-worker time
SINGLE_THREADED_BLAS = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def one_campaign(path: Path, workers: int) -> float:
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "emulator", "campaign", str(path), "--out", out, "--workers", str(workers),
               "--quiet"]  # fmt: skip
        t0 = time.perf_counter()
        subprocess.run(cmd, cwd=REPO, check=True, env={**os.environ, **SINGLE_THREADED_BLAS})
        return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--duration-s", type=float, default=2.0, help="simulated s per run (default 2.0)")
    parser.add_argument("--mode", choices=("offline", "lockstep"), default="offline")
    args = parser.parse_args(argv)
    base = REPO / "scenarios" / "paper" / "e3_fault_early.toml"
    walls: dict[int, list[float]] = {1: [], 2: []}
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench_campaign.toml"
        path.write_text(
            CAMPAIGN.format(base=base, mode=args.mode, duration_s=args.duration_s), encoding="utf-8"
        )
        one_campaign(path, 1)  # warm-up: numba's on-disk cache, the OS file cache
        for _ in range(args.repeats):
            for workers in (1, 2):
                walls[workers].append(one_campaign(path, workers))
    load_after = os.getloadavg()[0]
    med = {w: statistics.median(v) for w, v in walls.items()}
    result = {
        "runs": 20,
        "mode": args.mode,
        "duration_s_per_run": args.duration_s,
        "wall_s_1_worker": [round(x, 2) for x in walls[1]],
        "wall_s_2_workers": [round(x, 2) for x in walls[2]],
        "median_wall_s_1_worker": round(med[1], 2),
        "median_wall_s_2_workers": round(med[2], 2),
        "speedup_2_vs_1": round(med[1] / med[2], 3),
        "loadavg_1min_before": round(load_before, 2),
        "loadavg_1min_after": round(load_after, 2),
        "cpus": os.cpu_count(),
    }
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
