#!/usr/bin/env python3
"""The fault-time sweep's section of docs/results.md and its figure, from a finished campaign directory:

    .venv/bin/sbw-hil campaign campaigns/fault_time_sweep.toml --out runs/fault_time_sweep
    .venv/bin/python scripts/make_sweep_results.py [--dir runs/fault_time_sweep] [--wall-s S]

Reads DIR/results.csv (one row per run) and each run's trace.csv, copies that results.csv to
docs/results/fault_time_sweep.csv (the campaign's table as it came out), writes docs/results/fault_time_sweep.png
(per current loop: the ECU's detection latency and the healthy motor's RMS-current surge against the fault
time, one line per switch) and replaces the section between the fault-time-sweep markers of
docs/results.md (appended when there is none), leaving the rest of the file as it is.
"""

from __future__ import annotations

import argparse
import csv
import math
import shutil
import statistics
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

BEGIN = "<!-- fault-time-sweep:begin -->"
END = "<!-- fault-time-sweep:end -->"
LAWS = ("pi", "stsmc", "hinf", "sade-stsmc")
SWITCHES = ("S1", "S2", "S3", "S4", "S5", "S6")
FIGURE = "fault_time_sweep.png"
TABLE = "fault_time_sweep.csv"


def _float(text: str) -> float | None:
    return float(text) if text not in ("", None) else None


def fault_event(row: dict[str, str]) -> str:
    """The column prefix (event<i>_) of the row's fault event."""
    i = 1
    while f"event{i}_kind" in row and row[f"event{i}_kind"]:
        if row[f"event{i}_kind"] == "fault":
            return f"event{i}_"
        i += 1
    raise ValueError(f"run {row['run_id']}: no fault event")


def surges(run_dir: Path, t0: float) -> dict[str, float]:
    """surge_irms of each motor after the fault: max of irms from t0 on, minus irms(t0) (A)."""
    import numpy as np

    from emulator import metrics

    tr = metrics.read_trace(run_dir / "trace.csv")
    n = metrics.rms_window_ticks(metrics.RMS_WINDOW_S, float(tr["t"][1] - tr["t"][0]))
    k0 = int(np.argmin(np.abs(tr["t"] - t0)))
    out = {}
    for m, role in ((1, "faulty"), (2, "normal")):
        irms = metrics.moving_irms(tr[f"m{m}_ia"], tr[f"m{m}_ib"], tr[f"m{m}_ic"], n)
        out[role] = float(np.max(irms[k0:]) - irms[k0])
    return out


def collect(campaign_dir: Path) -> list[dict]:
    with (campaign_dir / "results.csv").open(newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    out = []
    for row in rows:
        rec = {"switch": row["faults.0.switch"], "t": float(row["faults.0.t"]), "law": row["controller"],
               "status": row["status"], "reason": row["reason"]}  # fmt: skip
        if row["status"] == "done":
            ev = fault_event(row)
            rec.update(
                latency_s=_float(row["detection_ecu_latency_s"]),
                code=_float(row["detection_ecu_fault_code"]),
                other=_float(row["detection_other_ecu_fault_tick"]),
                normal_peak=_float(row[f"{ev}normal_peak_irms"]),
                faulty_settling=_float(row[f"{ev}faulty_settling_time"]),
                **{
                    f"surge_{k}": v
                    for k, v in surges(campaign_dir / "runs" / row["run_id"], rec["t"]).items()
                },
            )
        out.append(rec)
    return out


def figure(records: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 4, figsize=(15, 7), sharex=True, sharey="row")
    for j, law in enumerate(LAWS):
        for sw in SWITCHES:
            rs = sorted((r for r in records if r["law"] == law and r["switch"] == sw and r["status"] == "done"),
                        key=lambda r: r["t"])  # fmt: skip
            t = [r["t"] for r in rs]
            lat = [r["latency_s"] * 1e3 if r["latency_s"] is not None else math.nan for r in rs]
            axes[0, j].plot(t, lat, marker="o", ms=3, label=sw)
            axes[1, j].plot(t, [r["surge_normal"] for r in rs], marker="o", ms=3, label=sw)
        axes[0, j].set_title(f"current loop {law}")
        axes[1, j].set_xlabel("fault time (s)")
    axes[0, 0].set_ylabel("ECU detection latency (ms)\n(gaps: not detected)")
    axes[1, 0].set_ylabel("healthy motor surge_irms (A)")
    axes[0, 0].legend(title="switch of motor 1", ncol=2, fontsize=8)
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    fig.suptitle("Fault-time sweep: open switch of motor 1 at t, 45 deg step, 10 N m per motor from 0.1 s, "
                 "isolation = detected")  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _ms(values: list[float]) -> str:
    return f"{statistics.median(values) * 1e3:.0f} / {max(values) * 1e3:.0f}" if values else "-"


def section(
    records: list[dict], wall_s: float | None, n_workers: int, load: str | None, note: str = ""
) -> str:
    done = [r for r in records if r["status"] == "done"]
    failed = [r for r in records if r["status"] != "done"]
    lines = [BEGIN, "## Fault-time sweep", "",
             "`campaigns/fault_time_sweep.toml`: each switch S1..S6 of motor 1's inverter opened at one of 20 "
             "fault times (0.02 .. 0.40 s) with each of the 4 current loops, 1 seed: 480 runs, offline "
             "(the lockstep trace without a bus). Base: the demo (45 deg steering-wheel step = 720 deg at the "
             "motor, reached by about 0.3 s; 10 N m per motor from 0.1 s; current-sensor noise 0.1 A; "
             "isolation = detected: the ECU diagnoses the fault from its own sampled currents and the "
             "supervisor hands the load over on its report); every run lasts 0.8 s.", "",
             "- command: `sbw-hil campaign campaigns/fault_time_sweep.toml --out runs/fault_time_sweep "
             f"--workers {n_workers}`, then `python scripts/make_sweep_results.py`"
             + (f"; campaign wall time {wall_s:.0f} s on {n_workers} local workers" if wall_s else "")
             + (f" (1-min load average {load} from the other work on the machine)" if load else ""),
             *([f"- {note}"] if note else []),
             f"- {len(done)} runs done, {len(failed)} failed"
             + (f" (first: {failed[0]['reason']})" if failed else ""),
             "- detected = the faulty motor's ECU reported a fault code; right = it named the opened switch; "
             "latency = from the fault to that report (median / max over the detected fault times, ms); "
             "false alarms = reports of the healthy ECU; surge = the healthy motor's surge_irms "
             "(max of its irms after the fault minus irms at the fault, A; median / max).", "",
             "| current loop | switch | detected | right switch | latency ms (median / max) | not detected at t (s) "
             "| false alarms | healthy surge A (median / max) |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for law in LAWS:
        for sw in SWITCHES:
            rs = sorted((r for r in done if r["law"] == law and r["switch"] == sw), key=lambda r: r["t"])
            det = [r for r in rs if r["latency_s"] is not None]
            right = [r for r in det if r["code"] == float(sw[1:])]
            missed = ", ".join(f"{r['t']:.2f}" for r in rs if r["latency_s"] is None) or "-"
            alarms = sum(r["other"] is not None for r in rs)
            surge = [r["surge_normal"] for r in rs]
            surge_text = f"{statistics.median(surge):.1f} / {max(surge):.1f}" if surge else "-"
            lines.append(f"| {law} | {sw} | {len(det)}/{len(rs)} | {len(right)}/{len(det)} | "
                         f"{_ms([r['latency_s'] for r in det])} | {missed} | {alarms} | {surge_text} |")  # fmt: skip
    det = [r for r in done if r["latency_s"] is not None]
    missed = [r for r in done if r["latency_s"] is None]
    wrong = [r for r in det if r["code"] != float(r["switch"][1:])]
    alarms = sum(r["other"] is not None for r in done)
    lines += ["", f"In all: {len(det)} of {len(done)} faults reported by the faulty motor's ECU within the run, "
              f"{len(wrong)} of them naming another switch, {alarms} false alarms of the healthy ECU."]  # fmt: skip
    if missed:
        lines[-1] += (f" Every fault not reported came at t >= {min(r['t'] for r in missed):.2f} s, i.e. "
                      "near or at the 720 deg standstill, where a switch whose phase current keeps one sign "
                      "(or stays near zero) leaves little for the detector to see; 'not detected' means no "
                      "report before the run's end (0.8 s), not a wrong one.")  # fmt: skip
    lines += ["", f"![fault-time sweep](results/{FIGURE})", "",
              f"The campaign's results.csv (one row per run, the columns of the campaign contract): "
              f"[results/{TABLE}](results/{TABLE}).", "", END]  # fmt: skip
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dir", default=str(REPO / "runs" / "fault_time_sweep"))
    parser.add_argument("--wall-s", type=float, help="the campaign's wall time, for the text")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--load", help="the load average during the campaign, for the text")
    parser.add_argument(
        "--note", default="", help="one more line for the text (e.g. which code ran the runs)"
    )
    args = parser.parse_args(argv)
    records = collect(Path(args.dir))
    docs = REPO / "docs"
    (docs / "results").mkdir(exist_ok=True)
    figure(records, docs / "results" / FIGURE)
    shutil.copyfile(Path(args.dir) / "results.csv", docs / "results" / TABLE)
    text = (docs / "results.md").read_text(encoding="utf-8") if (docs / "results.md").exists() else ""
    new = section(records, args.wall_s, args.workers, args.load, args.note)
    if BEGIN in text and END in text:
        text = text[: text.index(BEGIN)] + new + text[text.index(END) + len(END) :]
    else:
        text = text.rstrip("\n") + "\n\n" + new + "\n"
    (docs / "results.md").write_text(text, encoding="utf-8")
    print(f"wrote the fault-time sweep into {docs / 'results.md'} and {docs / 'results' / FIGURE}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
