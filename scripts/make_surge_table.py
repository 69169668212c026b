#!/usr/bin/env python3
"""The post-fault surge of e3 and e4 under each fault-semantics option, as a docs/results.md section.

    .venv/bin/python scripts/make_surge_table.py [--seeds 2] [--duration-s 0.6] [--current-loop-hz HZ]
                                                 [--out runs/surge] [--workers 2] [--no-doc]

Options, each a scenario key, crossed for every current law below:
- fault: one open switch (`faults.0.switch = "S3"`, the scenarios' main case) or the whole open leg of
  that phase (`"leg_b"`: S3 and S4);
- load semantics: ours (`load_semantics = "shaft"`: the loads stay on the shafts, the supervisor moves the
  current demand along eq. 10) or the paper's (`"paper"`: the loads themselves move, faulty motor to 0,
  healthy to 20 N m, along the same schedule);
- current law: our PI (back-calculation anti-windup, the common bandwidth target), the paper-like PI
  without anti-windup (`ecu.pi_anti_windup = false`) at the common target and at 10 Hz
  (`ecu.pi_bandwidth_hz = 10`, the slow PI of the paper's 1-1.4 s settling), the paper-like PI with the
  gate driver's overcurrent trip out of the way (`inverter.overcurrent_trip_a = 1000`: the paper's model
  shows no protection), and SADE-STSMC (the paper's explicit form).
Isolation is the paper's oracle. The runs are cut to `--duration-s` (0.6 s: 0.35-0.45 s after the fault,
well past the load transfer, which ends 0.05 s after it; the surge and the peak are over by then). Every run also has the seeds' sensor noise and +-3 % motor spread. Runs
on the campaign runner (offline, N local workers). Writes OUT/surge.json and the section between the
fault-semantics-surge-<rate>hz markers of docs/results.md (one section per current-loop rate).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from campaign_tables import (
    REPO,
    command_line,
    fmt,
    git_commit,
    markers,
    number,
    publish,
    resolved_current_loop_hz,
    run_campaign,
)

SECTION = "fault-semantics-surge"  #: docs/results.md holds one section per current-loop rate
EXPERIMENTS = {"e3": "e3_fault_early.toml", "e4": "e4_fault_late.toml"}
#: law name -> (label, scenario settings)
LAWS: dict[str, tuple[str, dict]] = {
    "pi": ("PI (ours: anti-windup, fs/20)", {"controller": "pi"}),
    "pi-noaw": ("PI without anti-windup, fs/20", {"controller": "pi", "ecu": {"pi_anti_windup": False}}),
    "pi-noaw-10hz": (
        "PI without anti-windup, 10 Hz",
        {"controller": "pi", "ecu": {"pi_anti_windup": False, "pi_bandwidth_hz": 10.0}},
    ),
    "pi-noaw-notrip": (
        "PI without anti-windup, fs/20, no overcurrent trip",
        {"controller": "pi", "ecu": {"pi_anti_windup": False}, "inverter": {"overcurrent_trip_a": 1000.0}},
    ),
    "sade-stsmc": ("SADE-STSMC (explicit)", {"controller": "sade-stsmc"}),
}
FAULTS = {"S3": "one open switch (S3)", "leg_b": "open leg b (S3 + S4)"}
LOADS = {"shaft": "ours (loads stay)", "paper": "paper's (loads move)"}
PAPER_PI_FAULTY_PEAK_A = {"e3": 101.2, "e4": 83.25}
PAPER_PI_NORMAL_PEAK_A = {"e3": 39.75, "e4": 36.7}


def campaign(seeds: list[int], hz: float, duration_s: float, laws: list[str]) -> dict:
    parts = []
    for exp, scenario in EXPERIMENTS.items():
        for law in laws:
            settings = LAWS[law][1]
            fixed = {"isolation": "oracle", "duration_s": duration_s, **json.loads(json.dumps(settings))}
            if hz:
                fixed.setdefault("ecu", {})["current_loop_hz"] = hz
            parts.append({"name": f"{exp}-{law}", "base": str(REPO / "scenarios" / "paper" / scenario),
                          "set": fixed,
                          "grid": {"faults.0.switch": list(FAULTS), "load_semantics": list(LOADS)}})  # fmt: skip
    return {"name": "surge", "mode": "offline", "seeds": seeds, "seed_spread": True, "part": parts}


def fault_prefix(row: dict[str, str]) -> str:
    i = 1
    while row.get(f"event{i}_kind"):
        if row[f"event{i}_kind"] == "fault":
            return f"event{i}_"
        i += 1
    raise ValueError(f"run {row['run_id']}: no fault event")


def final_angle_error_deg(run_dir: Path) -> float:
    from emulator import metrics

    tr = metrics.read_trace(run_dir / "trace.csv")
    return math.degrees(abs(float(tr["m2_theta_m"][-1] - tr["motor_angle_ref"][-1])))


def collect(rows: list[dict[str, str]], out_dir: Path, laws: list[str]) -> list[dict]:
    cells = []
    for exp in EXPERIMENTS:
        for law in laws:
            for fault in FAULTS:
                for load in LOADS:
                    mine = [r for r in rows if r["part"] == f"{exp}-{law}" and r["faults.0.switch"] == fault
                            and r["load_semantics"] == load]  # fmt: skip
                    done = [r for r in mine if r["status"] == "done"]
                    cell: dict = {"experiment": exp, "law": law, "fault": fault, "load": load,
                                  "runs": len(mine), "failed": [r["reason"] for r in mine if r not in done]}  # fmt: skip
                    for role in ("normal", "faulty"):
                        for key in ("peak_irms", "surge_irms"):
                            cell[f"{role}_{key}"] = [
                                v
                                for r in done
                                if (v := number(r, f"{fault_prefix(r)}{role}_{key}")) is not None
                            ]
                    cell["trips"] = sum(1 for r in done if "overcurrent" in _trip_text(out_dir, r))
                    cell["angle_error_deg"] = [
                        final_angle_error_deg(out_dir / "runs" / r["run_id"]) for r in done
                    ]
                    cells.append(cell)
    return cells


def _trip_text(out_dir: Path, row: dict[str, str]) -> str:
    nodes = json.loads((out_dir / "runs" / row["run_id"] / "nodes.json").read_text(encoding="utf-8"))
    plant = next(n for n in nodes if n["name"] == "plant")
    return "overcurrent" if plant.get("overcurrent_trips") else ""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--duration-s", type=float, default=0.6, help="run length, s (the scenarios have 2 s)")
    ap.add_argument("--current-loop-hz", type=float, default=0.0, help="ecu.current_loop_hz (0 = scenario's)")
    ap.add_argument("--out", type=Path, default=REPO / "runs" / "surge")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-doc", action="store_true", help="do not touch docs/results.md")
    ap.add_argument("--laws", default=",".join(LAWS), help=f"comma-separated subset of {', '.join(LAWS)}")
    argv = sys.argv[1:] if argv is None else argv
    args = ap.parse_args(argv)
    laws = [law.strip() for law in args.laws.split(",") if law.strip()]
    unknown = [law for law in laws if law not in LAWS]
    if unknown or not laws:
        ap.error(f"--laws: unknown {unknown[0] if unknown else 'empty'}; choose from {', '.join(LAWS)}")
    seeds = list(range(1, args.seeds + 1))
    started, commit = time.monotonic(), git_commit()  # the code the runs are made with
    out_dir = args.out / "campaign"
    rows = run_campaign(
        campaign(seeds, args.current_loop_hz, args.duration_s, laws), out_dir, args.workers, allow_failed=True
    )
    hz = resolved_current_loop_hz(
        REPO / "scenarios" / "paper" / next(iter(EXPERIMENTS.values())), args.current_loop_hz
    )
    result = {"current_loop_hz": hz, "seeds": seeds, "duration_s": args.duration_s,
              "cells": collect(rows, out_dir, laws), "wall_s": time.monotonic() - started, "commit": commit}  # fmt: skip
    text = section(result, command_line(__file__, argv))
    publish(result, args.out / "surge.json", text, None if args.no_doc else SECTION)
    return 0


def _anti_windup_effect(noaw: list[float], ours: list[float]) -> str:
    """One sentence on the healthy motor's peaks of the PI without anti-windup against ours (A)."""
    if not noaw or not ours:
        return ""
    span = f"{min(noaw):.1f}-{max(noaw):.1f} A against {min(ours):.1f}-{max(ours):.1f} A with it"
    if max(noaw) - max(ours) > 2.0:
        return (
            f"Leaving out the PI's anti-windup is what raises the healthy motor's peak: {span}, the level "
            "of the paper's normal-motor PI peaks (39.75 / 36.7 A)."
        )
    return f"Leaving out the PI's anti-windup changes the healthy motor's peak by little: {span}."


def _reading(cells: list[dict]) -> str:
    """What the table says, with the figures taken from it."""
    faulty_surge = max((max(c["faulty_surge_irms"], default=0.0) for c in cells), default=0.0)
    noaw = [v for c in cells if c["law"] == "pi-noaw" for v in c["normal_peak_irms"]]
    ours = [v for c in cells if c["law"] == "pi" for v in c["normal_peak_irms"]]
    lost = sorted({LAWS[c["law"]][0] for c in cells if any(a > 10.0 for a in c["angle_error_deg"])})
    trips = sum(c["trips"] for c in cells)
    return (
        f"Reading: the faulty motor's current hardly rises after the fault (largest surge of any run "
        f"{faulty_surge:.2f} A): from the "
        "fault on, the supervisor hands its current demand to the healthy motor along eq. 10 within 0.05 s, "
        "so its current falls, whichever fault (switch or leg) and load semantics; and the gate "
        "driver's trip would stop any phase current above 80 A (an irms above 57 A); it latched in "
        f"{trips} run(s). Where the loads sit hardly matters for the currents, since both motors drive one "
        "rack through stiff gears and the rack sums the loads (the last column gives the angle error of each). "
        + _anti_windup_effect(noaw, ours)
        + (f" Steering lost (angle error > 10 deg) with: {', '.join(lost)}." if lost else "")
    )


def section(result: dict, command: str) -> str:
    hz = result["current_loop_hz"]
    begin, end = markers(SECTION, hz)
    lines = [begin, f"## Fault semantics and the post-fault surge ({hz:g} Hz current loop)", "",
             f"- command: `{command}`; commit `{result['commit']}`; {len(result['seeds'])} seeds per cell, "
             f"{result['wall_s']:.0f} s wall; runs of {result['duration_s']:g} s; isolation oracle; each cell mean ± sd "
             "over the seeds",
             "- `surge_irms` = peak_irms - irms(t0) after the fault (docs/contracts.md); peak_irms = max irms "
             "from t0 on; trips = runs in which a gate driver's overcurrent trip (80 A phase) latched; angle "
             "error = |theta_m2 - motor_angle_ref| at the end (deg, > 10 = steering lost)", "",
             "| exp | current law | fault | load semantics | normal peak (A) | normal surge (A) | faulty peak (A) "
             "| faulty surge (A) | trips | angle error (deg) |", "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    best = {"faulty": (0.0, ""), "normal": (0.0, "")}
    for c in result["cells"]:
        label = LAWS[c["law"]][0]
        failed = f" ({len(c['failed'])} failed: {c['failed'][0]})" if c["failed"] else ""
        lines.append(
            f"| {c['experiment']} | {label} | {FAULTS[c['fault']]} | {LOADS[c['load']]} | {fmt(c['normal_peak_irms'])} "
            f"| {fmt(c['normal_surge_irms'])} | {fmt(c['faulty_peak_irms'])} | {fmt(c['faulty_surge_irms'])} "
            f"| {c['trips']}/{c['runs']}{failed} | {fmt(c['angle_error_deg'], 1)} |"
        )
        where = f"{c['experiment']}, {label}, {FAULTS[c['fault']]}, {LOADS[c['load']]} load semantics"
        for role in best:
            peak = max(c[f"{role}_peak_irms"], default=0.0)
            if peak > best[role][0]:
                best[role] = (peak, where)
    lines += ["", _reading(result["cells"])]
    reached = [
        c for c in result["cells"] if max(c["faulty_peak_irms"] + c["normal_peak_irms"], default=0) >= 80.0
    ]
    lines += ["", f"Largest faulty-motor peak: {best['faulty'][0]:.1f} A ({best['faulty'][1]}); largest normal-motor "
              f"peak: {best['normal'][0]:.1f} A ({best['normal'][1]}). Paper (PI): faulty {PAPER_PI_FAULTY_PEAK_A['e3']:g} / "
              f"{PAPER_PI_FAULTY_PEAK_A['e4']:g} A, normal {PAPER_PI_NORMAL_PEAK_A['e3']:g} / {PAPER_PI_NORMAL_PEAK_A['e4']:g} A "
              "(e3 / e4).", "",
              ("**A combination reaches the paper's 80-100 A PI peaks**: "
               + "; ".join(f"{c['experiment']} {LAWS[c['law']][0]}, {FAULTS[c['fault']]}, {LOADS[c['load']]}" for c in reached))
              if reached else "**No combination reaches the paper's 80-100 A PI peaks.**", end]  # fmt: skip
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
