#!/usr/bin/env python3
"""Fit ONE asymmetry parameter to the non-synchronous row of the paper's Table 2 and predict the others.

    .venv/bin/python scripts/fit_e1_asymmetry.py [--seeds 5] [--current-loop-hz HZ] [--out runs/e1_fit]
                                                 [--workers 2] [--no-doc]

The fitted parameter is motor 1's current-sensor gain error eps (``[sensors.motor1] current_gain =
[1 + eps] * 3``, the same on its three shunts; motor 2 keeps ideal shunts). Why this one: with one angle
loop both ECUs get the same iq*, and both current laws have integral action, so in steady state each ECU
makes its *measured* current equal iq*; the only asymmetry that leaves a steady current mismatch is one in
what the ECUs measure (gain or offset). A gain error is the larger of the two on an uncalibrated board
(+-1.2 %, see `SensorParams`) and, unlike an offset, its mismatch grows with the load as the paper's
steady values do (0.03 A at 10 N m, 0.15 A at 20 N m).

Method: e1 with coupling = none over a grid of eps, every seed (sensor noise and the +-3 % motor spread of
`sbw-hil paper`); the fitted eps minimises the sum of the squared relative errors of the four seed means
against (1.85, 0.03, -1.09, 0.15) A. At that eps the PID and fuzzy-PID couplings are run as predictions.
Each cell also gets the torque mismatch T_e1 - T_e2 (N m, the trace's electromagnetic torques) with the
same peak / steady definitions. Writes OUT/fit.json and the section between the e1-asymmetry-fit-<rate>hz markers
of docs/results.md.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from campaign_tables import (
    REPO,
    command_line,
    fmt,
    git_commit,
    markers,
    mean_sd,
    number,
    publish,
    resolved_current_loop_hz,
    run_campaign,
)

SECTION = "e1-asymmetry-fit"  #: docs/results.md holds one section per current-loop rate
SCENARIO = REPO / "scenarios" / "paper" / "e1_angle_step.toml"
PARAMETER = "sensors.motor1.current_gain"
#: the grid of motor 1's gain error, percent
EPS_GRID_PCT = (-1.0, -0.5, -0.25, 0.0, 0.25, 0.5, 1.0)
PAPER = {  # Table 2: coupling -> (0.1 s peak, steady, 0.5 s peak, steady), A
    "none": (1.85, 0.03, -1.09, 0.15),
    "pid": (1.80, 0.02, -0.95, 0.08),
    "fuzzy-pid": (1.70, 0.01, -0.83, 0.05),
}
CELLS = ("event1_peak_mismatch", "event1_steady_mismatch", "event2_peak_mismatch", "event2_steady_mismatch")
LABELS = ("0.1 s load mutation", "steady-state difference", "0.5 s load mutation", "steady-state difference")


def gain_of(eps_pct: float) -> list[float]:
    return [1.0 + eps_pct / 100.0] * 3


def campaign(name: str, seeds: list[int], fixed: dict, grid: dict) -> dict:
    return {"name": name, "mode": "offline", "seeds": seeds, "seed_spread": True,
            "base": str(SCENARIO), "set": fixed, "grid": grid}  # fmt: skip


def torque_cells(run_dir: Path) -> list[float | None]:
    """(peak, steady, peak, steady) of the torque mismatch T_e1 - T_e2 (N m) for e1's two load steps."""
    from emulator import metrics

    tr = metrics.read_trace(run_dir / "trace.csv")
    t = tr["t"]
    d = tr["m1_torque"] - tr["m2_torque"]
    t_end = float(t[-1] + (t[1] - t[0]))
    out: list[float | None] = []
    for t0, t_next in ((0.1, 0.5), (0.5, t_end)):
        out += list(metrics.peak_and_steady(t, d, t0, t_next))
    return out


def cells_of(rows: list[dict], out_dir: Path) -> dict:
    """Per cell: the seeds' current-mismatch values (A) and torque-mismatch values (N m)."""
    current = [[number(r, c) for r in rows] for c in CELLS]
    torques = [torque_cells(out_dir / "runs" / r["run_id"]) for r in rows]
    torque = [[row[i] for row in torques] for i in range(4)]
    return {"current_a": current, "torque_nm": torque}


def objective(means: list[float], paper: tuple[float, ...]) -> float:
    return sum(((m - p) / p) ** 2 for m, p in zip(means, paper))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--current-loop-hz", type=float, default=0.0, help="ecu.current_loop_hz (0 = scenario's)")
    ap.add_argument("--out", type=Path, default=REPO / "runs" / "e1_fit")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-doc", action="store_true", help="do not touch docs/results.md")
    ap.add_argument(
        "--grid",
        default=",".join(f"{e:g}" for e in EPS_GRID_PCT),
        help="comma-separated gain errors of motor 1, percent (default: %(default)s)",
    )
    argv = sys.argv[1:] if argv is None else argv
    args = ap.parse_args(argv)
    try:
        grid = [float(x) for x in args.grid.split(",")]
    except ValueError:
        ap.error(f"--grid: not a comma-separated list of numbers: {args.grid!r}")
    seeds = list(range(1, args.seeds + 1))
    fixed: dict = {"coupling": "none"}
    if args.current_loop_hz:
        fixed["ecu"] = {"current_loop_hz": args.current_loop_hz}
    started, commit = time.monotonic(), git_commit()  # the code the runs are made with
    rows = run_campaign(
        campaign("e1_fit", seeds, fixed, {PARAMETER: [gain_of(e) for e in grid]}),
        args.out / "fit",
        args.workers,
    )
    scan = []
    for eps in grid:
        mine = [r for r in rows if json.loads(r[PARAMETER]) == gain_of(eps)]
        cells = cells_of(mine, args.out / "fit")
        means = [mean_sd(v)[0] for v in cells["current_a"]]
        scan.append({"eps_pct": eps, "objective": objective(means, PAPER["none"]), **cells})
    best = min(scan, key=lambda s: s["objective"])
    predict_set = {**fixed, PARAMETER: gain_of(best["eps_pct"])}
    predict_set.pop("coupling")
    rows = run_campaign(
        campaign("e1_predict", seeds, predict_set, {"coupling": ["pid", "fuzzy-pid"]}),
        args.out / "predict",
        args.workers,
    )
    table = {"none": best}
    for coupling in ("pid", "fuzzy-pid"):
        table[coupling] = cells_of([r for r in rows if r["coupling"] == coupling], args.out / "predict")
    result = {
        "parameter": PARAMETER,
        "fitted_eps_pct": best["eps_pct"],
        "grid_pct": grid,
        "objective_scan": [{"eps_pct": s["eps_pct"], "objective": s["objective"]} for s in scan],
        "current_loop_hz": resolved_current_loop_hz(SCENARIO, args.current_loop_hz),
        "seeds": seeds,
        "table": table,
        "wall_s": time.monotonic() - started,
        "commit": commit,
    }
    text = section(result, command_line(__file__, argv))
    publish(result, args.out / "fit.json", text, None if args.no_doc else SECTION)
    return 0


def _peak_spread(cells: dict) -> str:
    """How much the non-synchronous peaks vary from seed to seed (the +-3 % motor spread and the noise)."""
    spreads = [mean_sd([v for v in cells["current_a"][i] if v is not None])[1] for i in (0, 2)]
    return (
        f"Seed-to-seed spread of the non-synchronous peaks: {spreads[0]:.2f} A (0.1 s) and {spreads[1]:.2f} A "
        "(0.5 s), from the seeds' +-3 % motor spread and sensor noise."
    )


def _within(mean: float, paper: float) -> str:
    return "yes" if abs(mean - paper) <= 0.2 * abs(paper) else "no"


def section(result: dict, command: str) -> str:
    eps = result["fitted_eps_pct"]
    hz = result["current_loop_hz"]
    begin, end = markers(SECTION, hz)
    lines = [begin, f"## Table 2 (e1) with a fitted sensor asymmetry ({hz:g} Hz current loop)", "",
             f"- command: `{command}`; commit `{result['commit']}`; {len(result['seeds'])} seeds; "
             f"{result['wall_s']:.0f} s wall",
             f"- fitted parameter (the only one): motor 1's current-sensor gain error eps, "
             f"`[sensors.motor1] current_gain = [1 + eps] * 3`, over the grid "
             f"{', '.join(f'{e:g}' for e in result['grid_pct'])} %: **eps = {eps:+g} %** (an uncalibrated "
             "shunt + amplifier is good for +-1.2 %); motor 2's shunts ideal; everything else as in Table 2.",
             "- fit: least squares of the relative errors of the four seed means of the non-synchronous row "
             "against the paper; the PID and fuzzy-PID rows are predictions at that eps, not fitted.",
             "- each cell: current mismatch d = irms1 - irms2 (A), mean ± sd over seeds (paper in parentheses),"
             " then the torque mismatch T_e1 - T_e2 (N m) with the same peak / steady definitions; "
             "'in 20 %' says whether the mean lies within +-20 % of the paper's value.", "",
             "| coupling | " + " | ".join(LABELS) + " |", "|---|" + "---|" * 4]  # fmt: skip
    for coupling, label in (("none", "Nonsynchronous (fitted)"), ("pid", "PID (prediction)"),
                            ("fuzzy-pid", "Fuzzy-PID (prediction)")):  # fmt: skip
        cells = result["table"][coupling]
        out = []
        for i in range(4):
            cur = [v for v in cells["current_a"][i] if v is not None]
            tq = [v for v in cells["torque_nm"][i] if v is not None]
            paper = PAPER[coupling][i]
            out.append(f"{fmt(cur)} A ({paper:g}; in 20 %: {_within(mean_sd(cur)[0], paper)}); {fmt(tq)} N m")
        lines.append(f"| {label} | " + " | ".join(out) + " |")
    lines += ["", "Objective over the grid (sum of squared relative errors, non-synchronous row): "
              + ", ".join(f"{s['eps_pct']:g} %: {s['objective']:.2f}" for s in result["objective_scan"]), "",
              "Why one parameter cannot give the whole row: a gain error moves the steady mismatch in "
              "proportion to the current (about eps x irms: 9.4 A irms at 10 N m per motor, 18.9 A at 20 N m), "
              "so it cannot give both 0.03 A and 0.15 A (a factor 5 for a factor 2 in current); and the "
              "paper's peaks of opposite sign (+1.85 A at 0.1 s, -1.09 A at 0.5 s) need an asymmetry whose "
              "transient changes sign with the operating point, which a gain error (one sign) is not. "
              + _peak_spread(result["table"]["none"]), end]  # fmt: skip
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
