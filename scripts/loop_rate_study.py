"""Convergence of the paper's Table 4/5 cells in the current-loop rate (docs/results.md, "Current-loop rate").

Runs e3 and e4 (scenarios/paper/) for all four current laws at `ecu.current_loop_hz` 1, 5, 10, 20 and 40 kHz
on the offline bench (5 seeds at 20 and 40 kHz, 1 elsewhere), writes every run's fault-event metrics to
docs/results/loop_rate_study.json, a figure of each cell against the rate to
docs/results/loop_rate_study.png, and the table + verdict into docs/results.md between the markers
`<!-- loop-rate-study -->` ... `<!-- /loop-rate-study -->`. It also measures acceptance item "PI at hold":
the demo with the PI law at the default rate, rows 0.3 s <= t < 0.4 s (before the fault), the healthy
motor's iq and iq_ref ripple (RMS about their mean over that window).

    .venv/bin/python scripts/loop_rate_study.py [--workers 2] [--quick]

`--quick` runs 0.4 s of each experiment and one seed everywhere (a smoke test of the script, not a result).
Converged (the criterion of the study): every cell's mean at 20 kHz within max(5 %, 0.01 s | 0.2 A) of its
mean at 40 kHz; a cell that does not settle (null) at one rate and does at the other is not converged.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

EXPERIMENTS = {"e3": "scenarios/paper/e3_fault_early.toml", "e4": "scenarios/paper/e4_fault_late.toml"}
LAWS = ("pi", "hinf", "stsmc", "sade-stsmc")
RATES_HZ = (1000, 5000, 10000, 20000, 40000)
SEEDS_AT = {20000: (1, 2, 3, 4, 5), 40000: (1, 2, 3, 4, 5)}
CELLS = (
    ("normal", "settling_time"),
    ("normal", "peak_irms"),
    ("faulty", "settling_time"),
    ("faulty", "peak_irms"),
)
#: absolute floors of the convergence band, per metric
FLOOR = {"settling_time": 0.01, "peak_irms": 0.2}
MARK_BEGIN, MARK_END = "<!-- loop-rate-study -->", "<!-- /loop-rate-study -->"


def run_one(job: tuple[str, str, int, int, float | None]) -> dict:
    from emulator import metrics
    from emulator.runner.offline import OfflineBench
    from emulator.scenario import load

    experiment, law, rate_hz, seed, duration_s = job
    sets = [f"controller={law}", f"ecu.current_loop_hz={rate_hz}", f"seed={seed}"]
    if duration_s is not None:
        sets.append(f"duration_s={duration_s}")
    scen = load(str(REPO / EXPERIMENTS[experiment]), sets)
    with tempfile.TemporaryDirectory() as tmp:
        OfflineBench(scen, Path(tmp)).run()
        result = metrics.compute(metrics.read_trace(Path(tmp) / "trace.csv"), scen.data)
    fault = next(e for e in result["events"] if e["kind"] == "fault")
    return {"experiment": experiment, "law": law, "rate_hz": rate_hz, "seed": seed, "fault": fault}


def hold_ripple(duration_s: float = 0.4) -> dict:
    """PI at hold on the demo: healthy motor (2) iq and iq_ref ripple over 0.3 s <= t < 0.4 s."""
    import numpy as np

    from emulator import metrics
    from emulator.runner.offline import OfflineBench
    from emulator.scenario import load

    out = {}
    for rate_hz in (1000, 20000):
        scen = load(
            str(REPO / "scenarios/demo.toml"),
            ["controller=pi", f"ecu.current_loop_hz={rate_hz}", f"duration_s={duration_s}"],
        )
        with tempfile.TemporaryDirectory() as tmp:
            OfflineBench(scen, Path(tmp)).run()
            trace = metrics.read_trace(Path(tmp) / "trace.csv")
        rows = (trace["t"] >= 0.3 - 1e-9) & (trace["t"] < 0.4 - 1e-9)
        out[str(rate_hz)] = {
            name: float(np.sqrt(np.mean((trace[name][rows] - trace[name][rows].mean()) ** 2)))
            for name in ("m2_iq", "m2_iq_ref")
        }
    return out


def mean_or_none(values: list[float | None]) -> float | None:
    if not values or any(v is None for v in values):
        return None
    return sum(values) / len(values)


def cell_means(results: list[dict]) -> dict:
    """(experiment, law, role, metric) -> rate -> mean over seeds (None if any seed did not settle)."""
    table: dict = {}
    for r in results:
        for role, metric in CELLS:
            key = (r["experiment"], r["law"], role, metric)
            table.setdefault(key, {}).setdefault(r["rate_hz"], []).append(r["fault"][role][metric])
    return {key: {rate: mean_or_none(v) for rate, v in by_rate.items()} for key, by_rate in table.items()}


def converged(a: float | None, b: float | None, metric: str) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return abs(a - b) <= max(0.05 * abs(b), FLOOR[metric])


def markdown(means: dict, ripple: dict, quick: bool, duration_s: float | None) -> str:
    lines = [
        MARK_BEGIN,
        "## Current-loop rate: convergence of Tables 4 and 5",
        "",
        f"`.venv/bin/python scripts/loop_rate_study.py{'' if duration_s is None else f' --duration {duration_s:g}'}` "
        "(offline bench, oracle isolation, the scenarios' own settings"
        + (
            ""
            if duration_s is None
            else f" but {duration_s:g} s long (settling judged against the last 10 % of that)"
        )
        + "; 5 seeds at 20 and 40 kHz, seed 1 elsewhere; cells are means over the seeds; "
        '"-" = did not settle within the run). Each current law is designed for its sample time '
        "(bandwidth target fs/20); the CAN cycle stays 1 ms, the supervisor reads the motor encoder "
        "(ThetaM) on the two-rate bench. Figure: `results/loop_rate_study.png`.",
        "",
    ]
    if quick:
        lines += ["**QUICK RUN (0.4 s, one seed): a smoke test, not a result.**", ""]
    rates = RATES_HZ
    head = (
        "| experiment | law | cell | " + " | ".join(f"{r // 1000} kHz" for r in rates) + " | 20 vs 40 kHz |"
    )
    lines += [head, "|---" * (len(rates) + 4) + "|"]
    bad = []
    for (experiment, law, role, metric), by_rate in sorted(means.items()):
        unit = "s" if metric == "settling_time" else "A"
        digits = 3 if metric == "settling_time" else 2
        cells = []
        for rate in rates:
            v = by_rate.get(rate)
            cells.append("-" if v is None else f"{v:.{digits}f}")
        ok = converged(by_rate.get(20000), by_rate.get(40000), metric)
        if not ok:
            bad.append(f"{experiment} {law} {role} {metric}")
        label = f"{role} {'settling' if metric == 'settling_time' else 'peak'} ({unit})"
        lines.append(
            f"| {experiment} | {law} | {label} | " + " | ".join(cells) + f" | {'yes' if ok else 'NO'} |"
        )
    lines.append("")
    n_cells = len(means)
    if bad:
        lines.append(
            f"Verdict: {n_cells - len(bad)} of {n_cells} cells are converged at 20 kHz "
            f"(within max(5 %, 0.01 s / 0.2 A) of 40 kHz); not converged: {', '.join(bad)}."
        )
    else:
        lines.append(
            f"Verdict: all {n_cells} cells are converged at 20 kHz (within max(5 %, 0.01 s / 0.2 A) of 40 kHz)."
        )
    lines += [
        "",
        "PI at hold (demo, `controller=pi`, rows 0.3 s <= t < 0.4 s, before the fault; healthy motor 2; ripple "
        "= RMS about the window mean):",
        "",
        "| current loop | iq ripple (A RMS) | iq_ref ripple (A RMS) |",
        "|---|---|---|",
    ]
    for rate, r in ripple.items():
        lines.append(f"| {int(rate) // 1000} kHz | {r['m2_iq']:.3f} | {r['m2_iq_ref']:.3f} |")
    lines += ["", MARK_END]
    return "\n".join(lines) + "\n"


def figure(means: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 4, figsize=(16, 7), sharex=True)
    for col, (role, metric) in enumerate(CELLS):
        for row, experiment in enumerate(EXPERIMENTS):
            ax = axes[row][col]
            for law in LAWS:
                by_rate = means.get((experiment, law, role, metric), {})
                xs = [r / 1000 for r in RATES_HZ if by_rate.get(r) is not None]
                ys = [by_rate[r] for r in RATES_HZ if by_rate.get(r) is not None]
                ax.plot(xs, ys, marker="o", label=law)
            ax.set_xscale("log")
            ax.set_title(f"{experiment}: {role} {metric}")
            ax.set_xlabel("current loop (kHz)")
            ax.set_ylabel("s" if metric == "settling_time" else "A")
            ax.grid(True, which="both", alpha=0.3)
    axes[0][0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def write_section(doc: Path, text: str) -> None:
    body = doc.read_text(encoding="utf-8")
    if MARK_BEGIN in body and MARK_END in body:
        before, rest = body.split(MARK_BEGIN, 1)
        after = rest.split(MARK_END, 1)[1].lstrip("\n")
        body = before + text + ("\n" + after if after else "")
    else:
        body = body.rstrip("\n") + "\n\n" + text
    doc.write_text(body, encoding="utf-8")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument(
        "--duration", type=float, default=None, help="run length, s (default: the scenarios' own 2 s)"
    )
    args = parser.parse_args()
    duration = 0.4 if args.quick else args.duration
    jobs = [
        (experiment, law, rate, seed, duration)
        for experiment in EXPERIMENTS
        for law in LAWS
        for rate in RATES_HZ
        for seed in ((1,) if args.quick else SEEDS_AT.get(rate, (1,)))
    ]
    jobs.sort(key=lambda j: -j[2])  # the slow (fast-rate) runs first: the pool ends evenly
    results = []
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for i, result in enumerate(pool.map(run_one, jobs), 1):
            results.append(result)
            print(
                f"{i}/{len(jobs)} {result['experiment']} {result['law']} {result['rate_hz']} Hz seed {result['seed']}",
                file=sys.stderr,
            )
        ripple_future = pool.submit(hold_ripple)
        ripple = ripple_future.result()
    out_dir = REPO / "docs" / "results"
    out_dir.mkdir(parents=True, exist_ok=True)
    suffix = "_quick" if args.quick else ""
    (out_dir / f"loop_rate_study{suffix}.json").write_text(
        json.dumps({"runs": results, "hold_ripple": ripple}, indent=1) + "\n", encoding="utf-8"
    )
    means = cell_means(results)
    figure(means, out_dir / f"loop_rate_study{suffix}.png")
    text = markdown(means, ripple, args.quick, duration)
    if not args.quick:
        write_section(REPO / "docs" / "results.md", text)
    print(text)
    return 0 if all(math.isfinite(r["fault"]["normal"]["peak_irms"]) for r in results) else 1


if __name__ == "__main__":
    raise SystemExit(main())
