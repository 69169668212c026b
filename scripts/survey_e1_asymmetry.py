#!/usr/bin/env python3
"""Which single asymmetry of a dual-motor rack could give the paper's non-synchronous row of Table 2?

    .venv/bin/python scripts/survey_e1_asymmetry.py [--current-loop-hz HZ] [--out runs/e1_survey]
                                                    [--workers 2] [--no-doc]

Every asymmetry the paper v2 issue names (current-sensor gain and offset, gear stiffness, backlash, Kt
tolerance, a load on one motor only), the paper's own Table 3 mismatch (motor 1's J, R, L) and a slow PI
current loop with the whole load on motor 1, one at a time on motor 1 over a grid of realistic sizes, with everything else nominal: e1 with coupling = none,
seed 1 without the seeds' noise and motor spread (`seed_spread` off), so that each cell is the asymmetry's
own effect and nothing else. For each asymmetry family the grid point nearest the paper's row
(1.85, 0.03, -1.09, 0.15) A (least squares of the relative errors, as `fit_e1_asymmetry.py` fits the gain)
is its best one-parameter fit; the section says whether any family reaches +-20 % on all four cells.
Writes OUT/survey.json and the section between the e1-asymmetry-survey-<rate>hz markers of docs/results.md.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from campaign_tables import (
    REPO,
    command_line,
    git_commit,
    markers,
    number,
    publish,
    resolved_current_loop_hz,
    run_campaign,
)
from fit_e1_asymmetry import CELLS, LABELS, PAPER, SCENARIO, objective, torque_cells

SECTION = "e1-asymmetry-survey"
NOMINAL_PSI_F_WB = 0.125  #: MotorParams.psi_f
NOMINAL_J_KGM2, NOMINAL_R_OHM, NOMINAL_L_H = 1.0e-3, 0.958, 3.95e-4  #: MotorParams J, R, Ld = Lq
NOMINAL_GEAR_STIFFNESS_NM_PER_RAD = 200.0  #: MechanicsParams.K_m1


@dataclass(frozen=True)
class Family:
    """One asymmetry: its name, what a grid value means, and the scenario keys a value sets."""

    name: str
    unit: str  #: how the grid values read ("%", "mA", "rad", "x")
    grid: tuple[float, ...]
    source: str  #: why these sizes

    def keys(self, value: float) -> dict:
        raise NotImplementedError


class SensorGain(Family):
    def keys(self, value: float) -> dict:
        return {"sensors": {"motor1": {"current_gain": [1.0 + value / 100.0] * 3}}}


class SensorOffset(Family):
    def keys(self, value: float) -> dict:
        return {"sensors": {"motor1": {"current_offset_a": [value / 1000.0, 0.0, 0.0]}}}


class GearStiffness(Family):
    def keys(self, value: float) -> dict:
        return {"mechanics": {"K_m1": NOMINAL_GEAR_STIFFNESS_NM_PER_RAD * (1.0 + value / 100.0)}}


class Backlash(Family):
    def keys(self, value: float) -> dict:
        return {"mechanics": {"backlash_m1_rad": value}}


class KtTolerance(Family):
    def keys(self, value: float) -> dict:
        return {"motor1": {"psi_f": NOMINAL_PSI_F_WB * (1.0 + value / 100.0)}}


class ElectricalMismatch(Family):
    def keys(self, value: float) -> dict:
        return {"motor1": {"J": NOMINAL_J_KGM2 * value, "R": NOMINAL_R_OHM * value,
                           "Ld": NOMINAL_L_H * value, "Lq": NOMINAL_L_H * value}}  # fmt: skip


class LoadOnOneMotor(Family):
    def keys(self, value: float) -> dict:
        # value = the share of each load step on motor 1 (1 = all of it, the paper's "applied to the
        # steering motor" read as one motor); the total of both shafts stays the scenario's 2 x 10 / 2 x 20
        return {"load": [{"t": 0.1, "motor": 1, "torque_nm": 20.0 * value},
                         {"t": 0.1, "motor": 2, "torque_nm": 20.0 * (1.0 - value)},
                         {"t": 0.5, "motor": 1, "torque_nm": 40.0 * value},
                         {"t": 0.5, "motor": 2, "torque_nm": 40.0 * (1.0 - value)}]}  # fmt: skip


class SlowPiWithOneMotorLoaded(LoadOnOneMotor):
    def keys(self, value: float) -> dict:
        # value = the PI current loop's bandwidth, Hz, with the whole load on motor 1: a loop slow enough
        # to lose tracking at a load step, where the load differs most between the motors
        return {"controller": "pi", "ecu": {"pi_bandwidth_hz": value}, **super().keys(1.0)}


FAMILIES = (
    SensorGain("motor 1's current-sensor gain error", "%", (-1.0, -0.5, 0.5, 1.0),
               "+-1.2 % uncalibrated shunt + amplifier (SensorParams)"),
    SensorOffset("motor 1's phase-a current-sensor offset", "mA", (-50.0, -20.0, 20.0, 50.0),
                 "+-50 mA INA240 offset before the ECU's zero calibration (SensorParams)"),
    GearStiffness("motor 1's gear stiffness K_m1", "%", (-50.0, -20.0, 20.0, 50.0),
                  "a second gear path of other make or wear; nominal 200 N m/rad"),
    Backlash("motor 1's gear backlash", "rad", (0.025, 0.05, 0.1),
             "10-20 arcmin at the gear output times G = 16 (MechanicsParams)"),
    KtTolerance("motor 1's Kt (psi_f) tolerance", "%", (-5.0, -3.0, 3.0, 5.0),
                "+-3 % of the seeds' production-lot spread, +-5 % catalogue"),
    ElectricalMismatch("motor 1's J, R, Ld, Lq times a factor", "x", (0.75, 0.9, 1.1, 1.25),
                       "0.75: the paper's own Table 3 mismatch"),
    LoadOnOneMotor("share of each load step on motor 1", "x", (0.5, 0.75, 1.0),
                   "1.0: the whole load on one shaft (the paper's 'applied to the steering motor')"),
    SlowPiWithOneMotorLoaded("PI current-loop bandwidth, whole load on motor 1", "Hz", (20.0, 50.0, 100.0),
                             "the loop made slow on purpose: the default targets fs/20 = 1 kHz at 20 kHz"),
)  # fmt: skip


def family_campaign(family: Family, fixed: dict) -> dict:
    parts = [{"name": f"{i}", "set": family.keys(v)} for i, v in enumerate(family.grid)]
    return {"name": "e1_survey", "mode": "offline", "seeds": [1], "seed_spread": False,
            "base": str(SCENARIO), "set": fixed, "part": parts}  # fmt: skip


def survey(fixed: dict, out: Path, workers: int) -> list[dict]:
    result = []
    for index, family in enumerate(FAMILIES):
        rows = run_campaign(family_campaign(family, fixed), out / f"family{index}", workers)
        points = []
        for i, value in enumerate(family.grid):
            (row,) = [r for r in rows if r["part"] == f"{i}"]
            current = [number(row, c) for c in CELLS]
            points.append({"value": value, "current_a": current,
                           "torque_nm": torque_cells(out / f"family{index}" / "runs" / row["run_id"]),
                           "objective": objective([c or 0.0 for c in current], PAPER["none"])})  # fmt: skip
        best = min(points, key=lambda p: p["objective"])
        result.append({"family": family.name, "kind": type(family).__name__, "unit": family.unit,
                       "source": family.source,
                       "points": points, "best_value": best["value"]})  # fmt: skip
    return result


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--current-loop-hz", type=float, default=0.0, help="ecu.current_loop_hz (0 = scenario's)")
    ap.add_argument("--out", type=Path, default=REPO / "runs" / "e1_survey")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-doc", action="store_true", help="do not touch docs/results.md")
    argv = sys.argv[1:] if argv is None else argv
    args = ap.parse_args(argv)
    fixed: dict = {"coupling": "none"}
    if args.current_loop_hz:
        fixed["ecu"] = {"current_loop_hz": args.current_loop_hz}
    started, commit = time.monotonic(), git_commit()
    families = survey(fixed, args.out, args.workers)
    result = {
        "current_loop_hz": resolved_current_loop_hz(SCENARIO, args.current_loop_hz),
        "paper": PAPER["none"],
        "families": families,
        "wall_s": time.monotonic() - started,
        "commit": commit,
    }
    publish(result, args.out / "survey.json", section(result, command_line(__file__, argv)),
            None if args.no_doc else SECTION)  # fmt: skip
    return 0


def _within_all(current: list[float | None]) -> bool:
    return all(c is not None and abs(c - p) <= 0.2 * abs(p) for c, p in zip(current, PAPER["none"]))


def _cells(values: list[float | None], digits: int) -> str:
    return " / ".join("n/a" if v is None else f"{v:+.{digits}f}" for v in values)


def _largest(families: list[dict], kinds: tuple[str, ...], cells: tuple[int, ...] = (0, 1, 2, 3)) -> float:
    """The largest |current cell| (of the given cells) over the families of the given kinds, A."""
    return max(abs(p["current_a"][i] or 0.0) for fam in families if fam["kind"] in kinds
               for p in fam["points"] for i in cells)  # fmt: skip


SENSOR_KINDS = ("SensorGain", "SensorOffset")
MECHANICAL_KINDS = ("GearStiffness", "Backlash", "KtTolerance", "ElectricalMismatch", "LoadOnOneMotor")
SLOW_LOOP_KINDS = ("SlowPiWithOneMotorLoaded",)


def _why(families: list[dict]) -> str:
    """The physical reason, told by what the table shows: whether the current loops track the mechanical
    and motor asymmetries (their cells stay below 0.05 A) or chatter, and what the slow loop leaves."""
    mechanical = _largest(families, MECHANICAL_KINDS)
    slow_peak = _largest(families, SLOW_LOOP_KINDS, (0, 2))
    slow_steady = _largest(families, SLOW_LOOP_KINDS, (1, 3))
    common = (
        "Without coupling one angle loop sends the same iq* to both ECUs, so d is the difference of the two "
        "current loops' tracking errors plus what the sensors put in; in steady state both loops integrate "
        "their *measured* error to zero, so only a sensor error leaves a steady current mismatch, in one sign "
        "at both steps and, for a gain error, in proportion to the current (a factor 2 from 10 to 20 N m; the "
        "paper's row has 5). "
    )
    if mechanical <= 0.05:
        tracked = (
            "A mechanical or motor asymmetry (stiffness, backlash, Kt, J/R/L, where the load sits) moves the "
            "motors' voltages and torques (a Kt tolerance shows in the torque column, not in the current one), "
            f"but the current loops track it: at most {mechanical:.3f} A here. "
        )
    else:
        tracked = (
            "At this rate the super-twisting law does not hold the currents still (its explicit form chatters "
            "at a low loop rate, see e1's scenario comment): the symmetric run (load share 0.5) gives d = 0 "
            "exactly, but any mechanical or motor asymmetry makes the two motors' ripple differ, and cells up "
            f"to {mechanical:.2f} A follow that do not grow with the asymmetry's size and change sign from one "
            "size to the next: they measure the ripple, not the asymmetry, and a fit to them would fit it. "
        )
    slow = (
        f"The slow PI with the whole load on motor 1 (no chattering law) gives transient peaks up to "
        f"{slow_peak:.2f} A and steady cells up to {slow_steady:.3f} A: "
        + (
            "a loop slow enough and a load that differs between the motors can make amperes of peak, but "
            "integral action still leaves no steady mismatch, so the steady cells need a sensor error as "
            "well: two parameters, not one."
            if slow_peak >= 0.5
            else "the gears keep the two motors' speeds, and so their back-EMFs, nearly equal, so both loops "
            "see nearly the same disturbance."
        )
    )
    return "Why: " + common + tracked + slow


def section(result: dict, command: str) -> str:
    hz = result["current_loop_hz"]
    begin, end = markers(SECTION, hz)
    paper = " / ".join(f"{p:+g}" for p in result["paper"])
    lines = [begin, f"## Table 2 (e1): every single asymmetry, one at a time ({hz:g} Hz current loop)", "",
             f"- command: `{command}`; commit `{result['commit']}`; {result['wall_s']:.0f} s wall",
             "- e1 with coupling = none, seed 1 without the seeds' noise and motor spread: each row is the "
             "asymmetry's own effect. Cells: " + ", ".join(LABELS) + f" of d = irms1 - irms2 (A; the paper: "
             f"{paper}), then the same of T_e1 - T_e2 (N m). 'fit': the grid point nearest the paper's row "
             "(least squares of the relative errors); 'in 20 %': all four current cells within +-20 %.", "",
             "| asymmetry (sizes from) | value | current mismatch (A) | torque mismatch (N m) | in 20 % |",
             "|---|---|---|---|---|"]  # fmt: skip
    reached = []
    for fam in result["families"]:
        for i, p in enumerate(fam["points"]):
            fit = " (fit)" if p["value"] == fam["best_value"] else ""
            ok = _within_all(p["current_a"])
            reached += [f"{fam['family']} = {p['value']:g} {fam['unit']}"] if ok else []
            name = f"{fam['family']} ({fam['source']})" if i == 0 else ""
            lines.append(f"| {name} | {p['value']:g} {fam['unit']}{fit} | "
                         f"{_cells(p['current_a'], 3)} | {_cells(p['torque_nm'], 2)} | "
                         f"{'yes' if ok else 'no'} |")  # fmt: skip
    verdict = ("Reached +-20 % on all four cells: " + "; ".join(reached)) if reached else (
        "No single asymmetry of any family reaches +-20 % on all four cells.")  # fmt: skip
    largest = max(abs(c or 0.0) for fam in result["families"] for p in fam["points"] for c in p["current_a"])
    lines += [
        "",
        verdict + f" The largest current cell of the whole table: {largest:.3f} A.",
        "",
        _why(result["families"]),
        end,
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
