#!/usr/bin/env python3
"""Synthesise the H-infinity current loop for a grid of sample times and store it in controllers/data/.

Usage: .venv/bin/python scripts/synth_hinf.py [--r-ohm 0.958] [--l-h 3.95e-4] [--out PATH]
Needs python-control and slycot (the `design` extra). The bench itself only reads the JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from controllers.current_loops.hinf import DATA_FILE
from controllers.current_loops.hinf_design import HinfWeights, design_for_ts, weights_dict
from controllers.current_loops.plant_model import AxisPlant
from controllers.design_targets import TS_MAX_S, TS_MIN_S


def ts_grid() -> list[float]:
    """17 log-spaced sample times over the supported range (ratio 1.26), the nearest of them replaced
    by the usual round values 1e-4, 2e-4, 5e-4, 1e-3 s."""
    n = 17
    grid = [float(f"{TS_MIN_S * (TS_MAX_S / TS_MIN_S) ** (i / (n - 1)):.6g}") for i in range(n)]
    for round_ts in (1e-4, 2e-4, 5e-4, 1e-3):
        nearest = min(range(n), key=lambda i: abs(math.log(grid[i] / round_ts)))
        grid[nearest] = round_ts
    return grid


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--r-ohm", type=float, default=0.958)
    parser.add_argument("--l-h", type=float, default=3.95e-4)
    parser.add_argument("--out", type=Path, default=DATA_FILE)
    args = parser.parse_args(argv)
    plant = AxisPlant(args.r_ohm, args.l_h)
    weights = HinfWeights()
    designs = []
    for ts in ts_grid():
        rec = design_for_ts(plant, ts, weights)
        designs.append(rec)
        print(
            f"ts={ts:.3e} s gamma={rec['gamma']:.3f} bw={rec['bandwidth_rad_s']:.0f}/{rec['target_bandwidth_rad_s']:.0f} "
            f"rad/s GM={rec['gain_margin_db']:.1f} dB PM={rec['phase_margin_deg']:.1f} deg",
            file=sys.stderr,
        )
    out = {
        "plant": {"r_ohm": plant.r_ohm, "l_h": plant.l_h},
        "weights": weights_dict(weights),
        "note": "continuous reduced controllers K(s)=num_s/den_s (V/A), discretised at run time (Tustin, "
        "prewarped at the bandwidth target); written by scripts/synth_hinf.py",
        "designs": designs,
    }
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {len(designs)} designs to {args.out}", file=sys.stderr)
    return 0 if all(math.isfinite(d["gamma"]) for d in designs) else 1


if __name__ == "__main__":
    raise SystemExit(main())
