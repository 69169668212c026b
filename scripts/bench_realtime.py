#!/usr/bin/env python3
"""Realtime across processes: all six nodes as OS processes on udp_multicast, `--clock realtime` at 1 kHz.

    scripts/bench_realtime.py [--scenario scenarios/realtime_60s.toml] [--duration S] [--out runs/realtime]
                              [--repeats 3]

Runs, inside a private network namespace (scripts/netns-run: multicast never leaves the machine),

    sbw-hil run SCENARIO --bus udp_multicast:239.74.163.2 --clock realtime --out OUT/realtime-I

`--repeats` times (I = 1, 2, ...), then `sbw-hil offline` of the same scenario (its trace equals the
lockstep trace, tests/bench) and reports, per run and as medians over the runs: the plant's tick lateness p50/p99/max (publish time - absolute deadline), deadline misses
(lateness >= one tick), command age (ticks between the duty frame the plant applied and the tick; 1 is
the design's one-sample delay), CPU per node process (getrusage at exit, as a share of its wall time),
the six processes' CPU per tick (whole processes with the plant's trace writer process, and their tick
loops alone: the recorder's is its receive-and-log loop), each run's outcome (completed, or the plant's reason for ending it early), the motors
the supervisor isolated (no motor is faulted in the scenario: each is a false one), whether can.log holds
every frame the nodes sent, what realtime hygiene
each node got (SCHED_FIFO, mlockall, ...), the realtime-vs-lockstep trace difference against the
tolerances stated in HOLD_RMS_TOLERANCE, and a histogram PNG of the lateness per run. Targets on this
2-core machine: p99 <= 200 us, misses <= 0.1 %, CPU <= 1 ms per tick. Writes OUT/realtime_report.md and
OUT/realtime_report.json.
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
GROUP = "239.74.163.2"
TARGET_P99_US = 200.0
TARGET_MISS_FRACTION = 1e-3
TARGET_CPU_PER_TICK_US = 1000.0  # all six processes together, per 1 ms tick
#: realtime vs lockstep trace: columns compared and the tolerance stated for each, as a fraction of the
#: column's largest magnitude in the lockstep trace (see the report for what the measured values mean)
COMPARED = ("m1_theta_m", "m2_theta_m", "rack_x", "m1_iq", "m2_iq", "m1_irms", "m2_irms")
SETTLED_AFTER_S = 1.0  # the hold phase: compared from here on (the step transient is timing-sensitive)
#: tolerance on the hold-phase RMS difference, as a fraction of the column's largest lockstep magnitude:
#: realtime uses the newest frames, so a late frame shifts a command by a tick; the angles and the rack
#: integrate that away (1 %), the currents carry it for a tick or two (5 %)
HOLD_RMS_TOLERANCE = {
    "m1_theta_m": 0.01,
    "m2_theta_m": 0.01,
    "rack_x": 0.01,
    "m1_iq": 0.05,
    "m2_iq": 0.05,
    "m1_irms": 0.05,
    "m2_irms": 0.05,
}


def sbw() -> list[str]:
    return [sys.executable, "-m", "emulator"]


def _overrides(duration: float | None, sets: list[str]) -> list[str]:
    items = ([f"duration_s={duration}"] if duration else []) + list(sets)
    return [arg for item in items for arg in ("--set", item)]


def run_realtime(scenario: Path, duration: float | None, out: Path, sets: list[str] = ()) -> None:
    overrides = _overrides(duration, sets)
    cmd = [
        str(REPO / "scripts" / "netns-run"),
        "--",
        *sbw(),
        "run",
        str(scenario),
        "--bus",
        f"udp_multicast:{GROUP}",
        "--clock",
        "realtime",
        "--out",
        str(out),
        "--no-figures",
        "--quiet",
        "--force",  # a run directory of an earlier call is replaced, never reported as this run's
        *overrides,
    ]
    print("$", " ".join(cmd), flush=True)
    done = subprocess.run(cmd, cwd=REPO)
    # a run that ended early (the plant's divergence: the run's own outcome, exit status 1) is measured
    # and reported like the others; one that left no nodes.json never ran
    if done.returncode != 0 and not (out / "nodes.json").exists():
        raise SystemExit(f"bench_realtime: the realtime run failed with status {done.returncode}")


def run_offline(scenario: Path, duration: float | None, out: Path, sets: list[str] = ()) -> None:
    overrides = _overrides(duration, sets)
    cmd = [
        *sbw(),
        "offline",
        str(scenario),
        "--out",
        str(out),
        "--no-figures",
        "--quiet",
        "--force",
        *overrides,
    ]
    print("$", " ".join(cmd), flush=True)
    subprocess.run(cmd, cwd=REPO, check=True)


def read_columns(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    body = np.array([[float(v) if v != "" else np.nan for v in row] for row in rows[1:]], dtype=float)
    return {name: body[:, i] for i, name in enumerate(header)}


def cpu_per_node(nodes: list[dict]) -> dict[str, dict]:
    out = {}
    for n in nodes:
        cpu = (
            n.get("process_cpu_user_s", 0.0)
            + n.get("process_cpu_system_s", 0.0)
            + n.get("children_cpu_s", 0.0)
        )
        wall = max(1e-9, n["end_time"] - n["start_time"])
        out[n["name"]] = {
            "cpu_s": round(cpu, 2),
            "wall_s": round(wall, 2),
            "cpu_share": round(cpu / wall, 3),
            "loop_cpu_s": n.get("cpu_s"),
            "involuntary_switches": n.get("involuntary_switches"),
        }
    return out


def compare_traces(realtime: dict, lockstep: dict, tick_s: float) -> dict[str, dict]:
    start = int(round(SETTLED_AFTER_S / tick_s))
    out = {}
    for col in COMPARED:
        a, b = realtime[col], lockstep[col]
        n = min(len(a), len(b))
        scale = float(np.max(np.abs(b[:n]))) or 1.0
        whole = np.abs(a[:n] - b[:n])
        hold = whole[start:] if n > start else whole
        out[col] = {
            "scale": scale,
            "max_abs": float(whole.max()),
            "max_rel": float(whole.max() / scale),
            "hold_max_rel": float(hold.max() / scale),
            "hold_rms_rel": float(np.sqrt(np.mean(hold**2)) / scale),
        }
    return out


def histogram(lateness_us: np.ndarray, path: Path, p99: float, rate: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    top = max(float(lateness_us.max()), TARGET_P99_US * 1.2)
    bins = np.logspace(0, np.log10(top + 1), 80)
    ax.hist(np.clip(lateness_us, 1.0, None), bins=bins, color="tab:blue")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.axvline(TARGET_P99_US, color="tab:red", ls="--", label=f"target p99 {TARGET_P99_US:g} us")
    ax.axvline(p99, color="tab:green", ls=":", label=f"measured p99 {p99:.0f} us")
    ax.set_xlabel("tick lateness (publish - deadline), us")
    ax.set_ylabel("ticks")
    ax.set_title(
        f"plant tick lateness, {len(lateness_us)} ticks at {rate}, six node processes, udp_multicast"
    )
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def supervisor_isolations(nodes: list[dict]) -> list[dict]:
    """The supervisor's mode changes of the run ([{tick, mode}]; empty when both motors ran throughout)."""
    supervisor = next((n for n in nodes if n["name"] == "supervisor"), {})
    return list(supervisor.get("mode_changes") or [])


def can_log_completeness(nodes: list[dict]) -> dict:
    """Whether can.log holds every frame of the run: the frames the nodes sent (nodes.json `frames_sent`)
    against those the recorder logged, and the datagrams the kernel dropped for its socket."""
    recorder = next(n for n in nodes if n["name"] == "recorder")
    sent = sum(n.get("frames_sent") or 0 for n in nodes)
    return {"frames_sent": sent, "frames_logged": recorder.get("frames_received"),
            "kernel_drops": recorder.get("kernel_drops")}  # fmt: skip


def analyse(rt_dir: Path, off_dir: Path, hist_path: Path) -> dict:
    """The figures of one realtime run (and its trace against the lockstep/offline one)."""
    nodes = json.loads((rt_dir / "nodes.json").read_text())
    plant = next(n for n in nodes if n["name"] == "plant")
    per_tick = read_columns(rt_dir / "tick_lateness_us.csv")
    lateness = per_tick["lateness_us"]
    ages = per_tick["command_age_ticks"]
    ages = ages[np.isfinite(ages)]
    ticks = len(lateness)
    misses = int(plant["deadline_misses"])
    p50, p99, pmax = (
        float(np.percentile(lateness, 50)),
        float(np.percentile(lateness, 99)),
        float(lateness.max()),
    )
    from emulator.scenario import tomllib

    tick_s = float(tomllib.loads((rt_dir / "scenario.toml").read_text())["tick_s"])
    rate = f"{1e-3 / tick_s:g} kHz"
    histogram(lateness, hist_path, p99, rate)
    trace = compare_traces(read_columns(rt_dir / "trace.csv"), read_columns(off_dir / "trace.csv"), tick_s)
    cpu = cpu_per_node(nodes)
    process_cpu_s = sum(c["cpu_s"] for c in cpu.values())
    loop_cpu_s = sum(c["loop_cpu_s"] or 0.0 for c in cpu.values())
    return {
        # "completed", or why the plant ended the run early (e.g. its divergence after gate-driver trips)
        "outcome": plant.get("end_reason") or "completed",
        # the supervisor's mode changes: the scenario faults no motor, so each is a healthy motor isolated
        # (a run can "complete" on one motor after losing the other in the start's slew)
        "isolations": supervisor_isolations(nodes),
        "overcurrent_trips": plant.get("overcurrent_trips", []),
        "watchdog_trips": plant.get("watchdog_trips", {}),
        # the plant's clock slips after host stalls (emulator.runner.clock): count, total ms, first ticks
        "clock_slips": plant.get("clock_slips") or {"count": 0, "total_ms": 0.0, "first": []},
        "ticks": ticks,
        "tick_s": tick_s,
        "rate": rate,
        "tick_lateness_us": {
            "p50": p50,
            "p99": p99,
            "p99.9": float(np.percentile(lateness, 99.9)),
            "max": pmax,
        },
        "deadline_misses": misses,
        "miss_fraction": misses / ticks,
        "lateness_target_met": p99 <= TARGET_P99_US and misses / ticks <= TARGET_MISS_FRACTION,
        "command_age_ticks": {
            "p50": float(np.percentile(ages, 50)),
            "p99": float(np.percentile(ages, 99)),
            "max": float(ages.max()),
            "share_over_1": float(np.mean(ages > 1)),
            "histogram": {str(int(a)): int(c) for a, c in zip(*np.unique(ages, return_counts=True))},
        },
        "cpu": cpu,
        # the six processes' whole CPU (start-up included) and their tick loops' alone, per bench tick
        "cpu_per_tick_us": {"processes": 1e6 * process_cpu_s / ticks, "tick_loops": 1e6 * loop_cpu_s / ticks},
        "cpu_target_met": 1e6 * process_cpu_s / ticks <= TARGET_CPU_PER_TICK_US,
        "realtime_applied": {n["name"]: n.get("realtime") for n in nodes if n.get("realtime")},
        "late_or_missing": {n["name"]: n.get("late_or_missing") for n in nodes if n.get("late_or_missing")},
        "can_log": can_log_completeness(nodes),
        "trace_vs_lockstep": trace,
        "trace_within_tolerance": all(v["hold_rms_rel"] <= HOLD_RMS_TOLERANCE[c] for c, v in trace.items()),
    }


def report_lines(result: dict, title: str) -> list[str]:
    lat = result["tick_lateness_us"]
    ticks, misses = result["ticks"], result["deadline_misses"]
    lines = [
        f"## {title} ({ticks} ticks at {result['rate']}, udp_multicast in a private netns)",
        "",
        f"- outcome: {result['outcome']}; gate-driver trips {len(result['overcurrent_trips'])}, duty "
        f"watchdog trips {result['watchdog_trips']}; motors isolated by the supervisor (no motor is "
        f"faulted: each is a false one) {result['isolations'] or 'none'}",
        f"- clock slips (the plant {'stalled' if result['clock_slips']['count'] else 'never stalled'} for "
        f"the slip threshold or longer): {result['clock_slips']['count']}, {result['clock_slips']['total_ms']:.1f} ms "
        f"in total, [tick, ms] {result['clock_slips']['first'][:8]}",
        f"- tick lateness: p50 {lat['p50']:.1f} us, p99 {lat['p99']:.1f} us, p99.9 {lat['p99.9']:.1f} us, "
        f"max {lat['max']:.1f} us (target p99 <= {TARGET_P99_US:g} us)",
        f"- deadline misses: {misses} of {ticks} ({100 * misses / ticks:.3f} %, target <= 0.1 %)",
        f"- CPU per tick, six processes: {result['cpu_per_tick_us']['processes']:.0f} us whole processes, "
        f"{result['cpu_per_tick_us']['tick_loops']:.0f} us in their tick loops (target <= "
        f"{TARGET_CPU_PER_TICK_US:g} us)",
        f"- command age (ticks): {result['command_age_ticks']['histogram']} (1 = the one-sample design delay)",
        f"- can.log: {result['can_log']['frames_logged']} of the {result['can_log']['frames_sent']} frames the "
        f"nodes sent; the kernel dropped {result['can_log']['kernel_drops']} for the recorder's socket",
        f"- realtime hygiene applied: {result['realtime_applied']}",
        "",
        "| node | CPU s | wall s | CPU share | involuntary switches |",
        "|---|---|---|---|---|",
    ]
    lines += [
        f"| {name} | {c['cpu_s']} | {c['wall_s']} | {c['cpu_share']} | {c['involuntary_switches']} |"
        for name, c in result["cpu"].items()
    ]
    lines += [
        "",
        f"Realtime vs lockstep trace (fraction of the column's largest magnitude; hold = from "
        f"{SETTLED_AFTER_S:g} s on; tolerance on the hold RMS):",
        "",
        "| column | whole run max | hold max | hold RMS | tolerance |",
        "|---|---|---|---|---|",
    ]
    lines += [
        f"| {c} | {v['max_rel']:.2e} | {v['hold_max_rel']:.2e} | {v['hold_rms_rel']:.2e} | "
        f"{HOLD_RMS_TOLERANCE[c]:.0e} |"
        for c, v in result["trace_vs_lockstep"].items()
    ]
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenario", type=Path, default=REPO / "scenarios" / "realtime_60s.toml")
    parser.add_argument("--duration", type=float, help="override duration_s (s)")
    parser.add_argument("--out", type=Path, default=REPO / "runs" / "realtime")
    parser.add_argument("--repeats", type=int, default=3, help="realtime runs; the report gives medians")
    parser.add_argument("--report-only", action="store_true", help="analyse the runs already in --out")
    parser.add_argument(
        "--set",
        dest="sets",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="scenario override for both runs (e.g. tick_s=0.005)",
    )
    args = parser.parse_args(argv)
    out = args.out.resolve()
    off_dir = out / "lockstep"
    rt_dirs = [out / f"realtime-{i + 1}" for i in range(args.repeats)]
    if not args.report_only:
        for rt_dir in rt_dirs:
            run_realtime(args.scenario.resolve(), args.duration, rt_dir, args.sets)
        run_offline(args.scenario.resolve(), args.duration, off_dir, args.sets)
    runs = [analyse(d, off_dir, out / f"tick_lateness_hist-{i + 1}.png") for i, d in enumerate(rt_dirs)]

    def median(path: tuple[str, ...]) -> float:
        values = []
        for run in runs:
            value = run
            for key in path:
                value = value[key]
            values.append(float(value))
        return float(np.median(values))

    summary = {
        "tick_lateness_p99_us": median(("tick_lateness_us", "p99")),
        "tick_lateness_p50_us": median(("tick_lateness_us", "p50")),
        "miss_fraction": median(("miss_fraction",)),
        "cpu_per_tick_us_processes": median(("cpu_per_tick_us", "processes")),
        "cpu_per_tick_us_tick_loops": median(("cpu_per_tick_us", "tick_loops")),
        "trace_within_tolerance_runs": sum(bool(r["trace_within_tolerance"]) for r in runs),
        "completed_runs": sum(r["outcome"] == "completed" for r in runs),
        "runs_without_isolation": sum(not r["isolations"] for r in runs),
    }
    summary["targets_met"] = {
        "lateness_p99": summary["tick_lateness_p99_us"] <= TARGET_P99_US,
        "misses": summary["miss_fraction"] <= TARGET_MISS_FRACTION,
        "cpu_per_tick": summary["cpu_per_tick_us_processes"] <= TARGET_CPU_PER_TICK_US,
        "trace": summary["trace_within_tolerance_runs"] == len(runs),
        "completed": summary["completed_runs"] == len(runs),
        "both_motors_throughout": summary["runs_without_isolation"] == len(runs),
    }
    command = " ".join(["scripts/bench_realtime.py", *(argv if argv is not None else sys.argv[1:])])
    result = {"command": command, "repeats": len(runs), "median": summary, "runs": runs}
    (out / "realtime_report.json").write_text(json.dumps(result, indent=2) + "\n")
    lines = [
        f"# Realtime across processes, {len(runs)} runs",
        "",
        f"command: `{command}`",
        "",
        f"Medians: tick lateness p50 {summary['tick_lateness_p50_us']:.1f} us, p99 "
        f"{summary['tick_lateness_p99_us']:.1f} us; deadline misses {100 * summary['miss_fraction']:.3f} %; "
        f"CPU per tick {summary['cpu_per_tick_us_processes']:.0f} us (six processes, whole), "
        f"{summary['cpu_per_tick_us_tick_loops']:.0f} us (tick loops); trace within tolerance in "
        f"{summary['trace_within_tolerance_runs']} of {len(runs)} runs; {summary['completed_runs']} of "
        f"{len(runs)} runs completed, {summary['runs_without_isolation']} of {len(runs)} with both motors "
        f"throughout. Targets met: {summary['targets_met']}",
        "",
    ]
    for i, run in enumerate(runs):
        lines += report_lines(run, f"Run {i + 1}") + [""]
    (out / "realtime_report.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
