#!/usr/bin/env python3
"""Measure the ECU's open-switch diagnosis in the bench: right code, latency, false alarms (a campaign).

    .venv/bin/python scripts/measure_detection.py [--seeds 5] [--jobs 2] [--tick-s 1e-3] [--json FILE]
    .venv/bin/python scripts/measure_detection.py --set ecu.current_loop_hz=20000 --seeds 1 --healthy-seeds 1
    add ``--set ecu.leg_test_current_a=10.0`` for the ECU's leg test (open leg vs one open switch)

Every run is the offline bench (the same nodes, frames and tick order as lockstep) with
``isolation = detected``, one seed = 0.1 A current noise, ADC and encoder quantisation and a +-3 %
parameter spread on both motors (``emulator.campaign.seeding``; the ECUs design from the nominal motor).

Faulty runs: 4 laws x {S1..S6, and with ``--legs`` the open legs a, b, c (both switches)} of motor 1 x
3 conditions x N seeds:
- ``slew``: the 720 deg angle step (e1's scenario), fault at 0.03 s while the motor accelerates;
- ``hold``: the same step, fault at 0.4 s while holding the end position against 10 N m;
- ``dlc``: the ISO 3888-1 double lane change (e2's scenario, motor 1 with J, R, L x 0.75), fault at
  0.65 s while the motors turn.
Each (law, condition, seed) also runs without the fault (the *twin*, a healthy run). The fault is *active*
from the first tick at which the twin carries more than 1 A in the faulted phase with a sign the open
switch blocks, and keeps carrying it for 3 ms, while the faulty run's true current there is clamped at
zero (the open switch takes current away; a clip at the tail of a half-wave does not count); a fault that never becomes active within the run is *latent* (its
switch never had to conduct: at a standstill only one switch per phase carries the current), and no
detector can see it. Latency is given from the gate fault and from activity (the first report), and
the final code's from the fault; the code must be the opened switch (``open_Sx``) or the opened leg
(``open_phase_x``). The healthy ECU (ecu2) must stay
quiet.

Healthy runs (any code is a false alarm): the twins plus e1 (load steps 10 N m at 0.1 s and 20 N m at
0.5 s), e2 (double lane change, 0.75 mismatch, both load steps) and the frame-loss scenario (lost and
corrupted SUP_MotorCmd frames) for each law and ``--healthy-seeds`` seeds; with ``--dead-time-s`` a few
of them again with the plant's switch-level inverter (``plant.model = "switching"``) and that dead time.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

LAWS = ("pi", "stsmc", "hinf", "sade-stsmc")
SWITCHES = ("S1", "S2", "S3", "S4", "S5", "S6")
LEGS = {"a": ("S1", "S2"), "b": ("S3", "S4"), "c": ("S5", "S6")}
#: condition -> (scenario file, fault time s, run duration s)
CONDITIONS = {
    "slew": ("scenarios/paper/e1_angle_step.toml", 0.03, 0.25),
    "hold": ("scenarios/paper/e1_angle_step.toml", 0.4, 0.6),
    "dlc": ("scenarios/paper/e2_double_lane_change.toml", 0.65, 0.9),
}
HEALTHY = {
    "e1": ("scenarios/paper/e1_angle_step.toml", 1.0),
    "e2": ("scenarios/paper/e2_double_lane_change.toml", 1.0),
    "frame_loss": ("scenarios/faults/frame_loss.toml", 0.9),
}
ACTIVE_A = 1.0  #: the twin carries at least this in the faulted phase, with the blocked sign, A
CLAMPED_A = 0.05  #: and the faulty run holds it within this of zero, A
ACTIVE_FOR_S = 3e-3  #: and the twin keeps carrying it this long, s
FAULT_CODES = {
    **{s: 1 + i for i, s in enumerate(SWITCHES)},
    **{f"leg_{p}": 7 + i for i, p in enumerate(LEGS)},
}


@dataclass
class Job:
    kind: str  # "fault" or "healthy"
    scenario: str
    overrides: list[str]
    law: str
    seed: int
    condition: str = ""
    target: str = ""  # S1..S6, leg_a..leg_c, "" for a healthy run
    fault_t: float = 0.0
    twin: bool = False
    label: str = ""


@dataclass
class Result:
    job: Job
    ecu1_code: int = 0
    ecu1_tick: int | None = None
    ecu2_code: int = 0
    ecu2_tick: int | None = None
    ecu1_code_s: float | None = None  # time of the detector's last code change (leg test: the phase code), s
    currents: list = field(default_factory=list)  # motor 1 true (ia, ib, ic) per tick (fault groups only)
    wall_s: float = 0.0


def run_job(job: Job) -> Result:
    from emulator import scenario
    from emulator.campaign.seeding import seed_overrides
    from emulator.runner.offline import OfflineBench

    base = scenario.load(REPO / job.scenario, job.overrides)
    scen = scenario.load(REPO / job.scenario, job.overrides + seed_overrides(job.seed, base.data))
    bench = OfflineBench(scen, None)
    currents: list = []
    if job.kind == "fault":
        plant_logic = bench.plant
        publish = plant_logic.publish

        def traced_publish(k, realtime=False):
            currents.append(plant_logic.plant.phase_currents(1))
            return publish(k, realtime)

        plant_logic.publish = traced_publish
    t0 = time.perf_counter()
    bench.run()
    e1, e2 = bench.nodes["ecu1"], bench.nodes["ecu2"]
    det = e1.detector
    code_s = det.code_tick * det.sample_period_s if det is not None and det.code_tick is not None else None
    return Result(
        job,
        e1.fault_code,
        e1.fault_tick,
        e2.fault_code,
        e2.fault_tick,
        code_s,
        currents,
        time.perf_counter() - t0,
    )


def fault_entries(target: str, t: float) -> str:
    switches = LEGS[target[-1]] if target.startswith("leg_") else (target,)
    items = ",".join(f"'{s}'" for s in switches)
    return f"faults=[{{t={t!r},kind='gate_open',motor=1,switches=[{items}]}}]"


def make_jobs(args) -> list[Job]:
    common = ['isolation="detected"', "ecu.detector=true", f"tick_s={args.tick_s!r}", *args.set]
    jobs: list[Job] = []
    targets = list(SWITCHES if args.switches is None else args.switches) + (
        [f"leg_{p}" for p in LEGS] if args.legs else []
    )
    for law in LAWS:
        for cond, (path, t_fault, duration) in CONDITIONS.items():
            if args.conditions and cond not in args.conditions:
                continue
            if args.observe_s > 0:
                duration = t_fault + args.observe_s
            for seed in range(1, args.seeds + 1):
                over = common + [f'controller="{law}"', f"duration_s={duration!r}"]
                jobs.append(
                    Job(
                        "fault",
                        path,
                        over + ["faults=[]"],
                        law,
                        seed,
                        cond,
                        "",
                        t_fault,
                        True,
                        f"twin {cond}",
                    )
                )
                for target in targets:
                    jobs.append(
                        Job(
                            "fault",
                            path,
                            over + [fault_entries(target, t_fault)],
                            law,
                            seed,
                            cond,
                            target,
                            t_fault,
                        )
                    )
        for name, (path, duration) in HEALTHY.items():
            for seed in range(1, args.healthy_seeds + 1):
                over = common + [f'controller="{law}"', f"duration_s={duration!r}"]
                jobs.append(Job("healthy", path, over, law, seed, label=name))
        if args.dead_time_s > 0:
            for name in ("e1", "e2"):
                path, duration = HEALTHY[name]
                over = common + [
                    f'controller="{law}"',
                    f"duration_s={duration!r}",
                    'plant.model="switching"',
                    f"inverter.dead_time_s={args.dead_time_s!r}",
                ]
                jobs.append(Job("healthy", path, over, law, 1, label=f"{name} switch-level dead time"))
    return jobs


def first_blocked_tick(faulty: list, twin: list, target: str, k_fault: int, tick_s: float) -> int | None:
    """First tick >= k_fault from which the healthy twin carries at least ACTIVE_A in the faulted phase with
    a sign the open switch(es) block, and keeps carrying it for ACTIVE_FOR_S, while the faulty run's phase
    current is clamped at zero (the clip at the tail of a half-wave does not count)."""
    switches = LEGS[target[-1]] if target.startswith("leg_") else (target,)
    phase = (int(switches[0][1]) - 1) // 2
    signs = [1.0 if int(s[1]) % 2 else -1.0 for s in switches]  # S1/S3/S5 block positive current
    n = min(len(faulty), len(twin))
    span = max(1, int(round(ACTIVE_FOR_S / tick_s)))

    def blocked(k: int, sign: float) -> bool:
        return sign * twin[k][phase] >= ACTIVE_A

    for k in range(k_fault, n - span):
        if abs(faulty[k][phase]) > CLAMPED_A:
            continue
        if any(all(blocked(j, sign) for j in range(k, k + span)) for sign in signs):
            return k
    return None


def analyse(results: list[Result], tick_s: float) -> dict:
    twins = {(r.job.law, r.job.condition, r.job.seed): r for r in results if r.job.twin}
    faulty, healthy = [], []
    for r in results:
        j = r.job
        if j.kind == "healthy" or j.twin:
            healthy.append(
                {
                    "law": j.law,
                    "label": j.label,
                    "seed": j.seed,
                    "alarms": int(bool(r.ecu1_code)) + int(bool(r.ecu2_code)),
                    "codes": [r.ecu1_code, r.ecu2_code],
                }
            )
            continue
        twin = twins[(j.law, j.condition, j.seed)]
        k_fault = int(round(j.fault_t / tick_s))
        active = first_blocked_tick(r.currents, twin.currents, j.target, k_fault, tick_s)
        expected = FAULT_CODES[j.target]
        entry = {
            "law": j.law,
            "condition": j.condition,
            "seed": j.seed,
            "target": j.target,
            "code": r.ecu1_code,
            "expected": expected,
            "ecu2_code": r.ecu2_code,
            "active_tick": active,
            "fault_tick": k_fault,
            "latency_s": (r.ecu1_tick - k_fault) * tick_s if r.ecu1_tick is not None else None,
            "code_latency_s": r.ecu1_code_s - j.fault_t if r.ecu1_code_s is not None else None,
            "latency_from_active_s": (r.ecu1_tick - active) * tick_s
            if r.ecu1_tick is not None and active is not None
            else None,
        }
        if active is None:
            entry["outcome"] = (
                "latent"
                if not r.ecu1_code
                else ("latent, code " + ("right" if r.ecu1_code == expected else "WRONG"))
            )
        elif not r.ecu1_code:
            entry["outcome"] = "MISSED"
        else:
            entry["outcome"] = "right" if r.ecu1_code == expected else "WRONG"
        faulty.append(entry)
    return {"faulty": faulty, "healthy": healthy}


def source_commit() -> str | None:
    """The commit the runs came from (``git describe --always --dirty`` of this checkout), None outside git."""
    try:
        done = subprocess.run(
            ["git", "-C", str(REPO), "describe", "--always", "--dirty"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() or None


def _fmt_ms(values: list[float]) -> str:
    if not values:
        return "-"
    ms = [1e3 * v for v in values]
    return f"{statistics.median(ms):.1f} / {max(ms):.1f}"


def summary(data: dict) -> str:
    lines = []
    faulty = data["faulty"]
    lines.append(
        "| law | condition | fault | runs | active | right code | wrong | missed | latent | "
        "latency from fault, median / max (ms) | from activity, median / max (ms) | "
        "final code from fault, median / max (ms) | ECU2 alarms |"
    )
    lines.append("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for law in LAWS:
        for cond in CONDITIONS:
            for group, pick in (
                ("switch", lambda e: not e["target"].startswith("leg_")),
                ("leg", lambda e: e["target"].startswith("leg_")),
            ):
                rows = [e for e in faulty if e["law"] == law and e["condition"] == cond and pick(e)]
                if not rows:
                    continue
                act = [e for e in rows if e["active_tick"] is not None]
                right = [e for e in act if e["outcome"] == "right"]
                wrong = [e for e in rows if "WRONG" in e["outcome"]]
                missed = [e for e in rows if e["outcome"] == "MISSED"]
                latent = [e for e in rows if e["active_tick"] is None]
                lat = [e["latency_s"] for e in right]
                lat_a = [e["latency_from_active_s"] for e in right]
                lat_c = [e["code_latency_s"] for e in right]
                lines.append(
                    f"| {law} | {cond} | {'S1..S6' if group == 'switch' else 'legs a, b, c'} | {len(rows)} | "
                    f"{len(act)} | {len(right)} | {len(wrong)} | {len(missed)} | {len(latent)} | "
                    f"{_fmt_ms(lat)} | {_fmt_ms(lat_a)} | {_fmt_ms(lat_c)} | "
                    f"{sum(1 for e in rows if e['ecu2_code'])} |"
                )
    healthy = data["healthy"]
    lines.append("")
    lines.append("| healthy runs | runs | drives | false alarms |")
    lines.append("|---|---|---|---|")
    labels = sorted({h["label"] for h in healthy})
    for label in labels:
        rows = [h for h in healthy if h["label"] == label]
        lines.append(f"| {label} | {len(rows)} | {2 * len(rows)} | {sum(h['alarms'] for h in rows)} |")
    lines.append(f"| all | {len(healthy)} | {2 * len(healthy)} | {sum(h['alarms'] for h in healthy)} |")
    return "\n".join(lines)


def paper_tables(work: Path, n_seeds: int, jobs: int, overrides: list[str]) -> str:
    """Tables 4 and 5 (e3, e4) with isolation = detected beside the paper's oracle isolation, through the
    paper pipeline's own runs and tables (offline bench, the same seeds, ``overrides`` on every run), as
    markdown."""
    from emulator.paper import report, tables
    from emulator.paper.experiments import EXPERIMENTS, cases
    from emulator.paper.runs import BenchChoice, run_all

    chosen = [c for c in cases(("main", "detected")) if EXPERIMENTS[c.experiment].kind == "fault"]
    choice = BenchChoice(mode="offline", overrides=tuple(overrides))
    work.mkdir(parents=True, exist_ok=True)
    results = run_all(work, chosen, list(range(1, n_seeds + 1)), choice, workers=jobs)
    (work / "results.json").write_text(json.dumps({"results": results}, indent=1) + "\n", encoding="utf-8")
    lines = []
    for key in ("e3", "e4"):
        exp = EXPERIMENTS[key]
        oracle = tables.means(tables.fault_stats(results, key, "main"))
        lines += [
            f"#### Table {exp.table} ({key}) with isolation = detected (oracle means in parentheses)",
            "",
        ]
        lines += tables.fault_table(results, key, "detected", reference=oracle) + [""]
        lines += (
            ["Detection (latency from the injected fault):", ""] + tables.detection_table(results, key) + [""]
        )
        lines += report._flattery_lines(results, key) + [""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5, help="seeds 1..N of the faulty runs")
    parser.add_argument("--healthy-seeds", type=int, default=5, help="seeds 1..N of each healthy scenario")
    parser.add_argument(
        "--tick-s", type=float, default=1e-3, help="bench tick = current-loop sample period, s"
    )
    parser.add_argument("--no-legs", dest="legs", action="store_false", help="leave out the open legs")
    parser.add_argument(
        "--switches", nargs="*", choices=SWITCHES, help="only these switches (none given: the open legs only)"
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help='scenario override for every run (e.g. plant.model="switching")',
    )
    parser.add_argument("--conditions", nargs="*", choices=tuple(CONDITIONS), help="only these conditions")
    parser.add_argument(
        "--dead-time-s",
        type=float,
        default=0.0,
        help="also run e1 and e2 per law with the switch-level inverter and this dead time",
    )
    parser.add_argument(
        "--observe-s",
        type=float,
        default=0.0,
        help="end each faulty run this long after its fault (default: the condition's full duration)",
    )
    parser.add_argument("--jobs", type=int, default=2, help="worker processes")
    parser.add_argument("--json", type=Path, help="write every run's outcome here")
    parser.add_argument(
        "--paper-tables",
        type=Path,
        metavar="WORK",
        help="instead: Tables 4 and 5 with isolation = detected vs oracle (paper runs into WORK), markdown",
    )
    args = parser.parse_args(argv)
    if args.paper_tables:
        t0 = time.perf_counter()
        text = paper_tables(args.paper_tables, args.seeds, args.jobs, args.set)
        print(f"{text}\n({time.perf_counter() - t0:.0f} s wall, {args.jobs} processes)")
        return 0
    jobs = make_jobs(args)
    t0 = time.perf_counter()
    results: list[Result] = []
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for i, result in enumerate(pool.map(run_job, jobs, chunksize=4)):
            results.append(result)
            if sys.stderr.isatty():
                print(f"\r{i + 1}/{len(jobs)} runs", end="", file=sys.stderr)
    wall = time.perf_counter() - t0
    data = analyse(results, args.tick_s)
    data["commit"] = source_commit()
    data["command"] = "python scripts/measure_detection.py " + " ".join(
        argv if argv is not None else sys.argv[1:]
    )
    data["runs"] = len(jobs)
    data["wall_s"] = wall
    print(f"\n{len(jobs)} runs at tick_s = {args.tick_s:g} s in {wall:.0f} s wall ({args.jobs} processes)")
    print(summary(data))
    bad = [e for e in data["faulty"] if e["outcome"] in ("MISSED",) or "WRONG" in e["outcome"]]
    for e in bad:
        print("  ", e)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(data, indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
