"""The one report.md of `sbw-hil paper`: Tables 2-5, detected isolation, the extra cases, the claims,
the SADE tuning comparison and the figures, with the command, commit and seeds that produced it."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

from emulator.campaign import seeding as seeds_mod
from emulator.paper.claims import build_claims, claim_lines
from emulator.paper.experiments import CONTROLLER_LABELS, CONTROLLERS, EXPERIMENTS
from emulator.paper.reasons import is_single_rate, reasons_for
from emulator.paper.tables import (
    Stat,
    detection_table,
    extras_stats,
    fault_stats,
    fault_table,
    means,
    select,
    sync_table,
)
from emulator.protocol.bench import other_motor

REPO = Path(__file__).resolve().parents[2]


def git_commit() -> str:
    """HEAD, with "(with uncommitted changes)" when code or inputs differ from it; the regenerated outputs
    themselves (docs/results.md and docs/results/, which `scripts/make_results.py` clears first) do not count."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            [
                "git",
                "status",
                "--porcelain",
                "--untracked-files=no",
                "--",
                ".",
                ":!docs/results.md",
                ":!docs/results",
            ],
            cwd=REPO,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown (no git)"
    return head + (" (with uncommitted changes)" if dirty else "")


def _extra_table(results, experiment, rows: list[tuple[str, str, str]]) -> list[str]:
    """rows: (label, group, variant) -> normal/faulty peak and settling, chattering of the healthy motor."""
    lines = [
        "| case | normal peak (A) | normal settling (s) | faulty peak (A) | faulty settling (s) | "
        "healthy-motor chattering (A) | final angle error (deg) |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, group, variant in rows:
        runs = select(results, experiment, group, variant)
        if not runs:
            continue
        st = fault_stats(results, experiment, group, (variant,))
        chatter = Stat.of(r["extras"][f"chatter_m{other_motor(r['detection']['motor'])}_a"] for r in runs)
        angle = extras_stats(results, experiment, group, variant)["final_angle_error_deg"]
        lines.append(
            f"| {label} | {st[('normal', 'peak_irms')][variant].text()} | "
            f"{st[('normal', 'settling_time')][variant].text(3)} | {st[('faulty', 'peak_irms')][variant].text()} | "
            f"{st[('faulty', 'settling_time')][variant].text(3)} | {chatter.text(3)} | {angle.text(2)} |"
        )
    return lines


def _rate_text(results: list[dict]) -> str:
    """The current-loop rate(s) and CAN tick(s) the runs used (from their resolved scenarios)."""
    rates = sorted({r.get("current_loop_hz") for r in results if r.get("current_loop_hz")})
    ticks = sorted({r.get("tick_s") for r in results if r.get("tick_s")})
    if not rates or not ticks:
        return "current-loop rate not recorded in these results"
    rate = " and ".join(f"{hz / 1e3:g} kHz" for hz in rates)
    tick = " and ".join(f"{t * 1e3:g} ms" for t in ticks)
    single = " (the single-rate bench: current loop at the CAN rate)" if is_single_rate(results) else ""
    return f"**current loop {rate}**, CAN tick {tick}{single}"


def write(
    out_dir: Path,
    results: list[dict],
    *,
    command: str,
    choice_text: str,
    seeds: list[int],
    smoke: bool,
    wall_s: float,
    tuning: dict | None,
    figures: list[str],
    figure_prefix: str = "",
    tuning_figure: str | None = None,
) -> Path:
    """report.md of a paper run: how it was produced, Tables 2-5, the claims, tuning, figures, runs."""
    exps = {r["case"]["experiment"] for r in results}
    lines = _production_lines(results, command, choice_text, seeds, smoke, wall_s)
    for exp in EXPERIMENTS.values():
        if exp.key in exps:
            lines += _experiment_lines(results, exp)
    lines += _claims_section(results)
    if tuning is not None:
        from emulator.paper.tuning import tuning_lines

        lines += ["## SADE tuning of the STSMC gains vs scipy DE (same budget)", ""]
        lines += tuning_lines(tuning, (figure_prefix + tuning_figure) if tuning_figure else None) + [""]
    if figures:
        lines += ["## Figures (first seed; in the style of the paper's Figures 6-9)", ""]
        lines += [f"![{name}]({figure_prefix}{name})" for name in figures] + [""]
    lines += ["## Runs", "", "| run | bus | wall (s) |", "|---|---|---|"]
    lines += [f"| {r['run_id']} | {r['bus']} | {r['wall_s']:.1f} |" for r in results]
    path = out_dir / "report.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _production_lines(
    results: list[dict], command: str, choice_text: str, seeds: list[int], smoke: bool, wall_s: float
) -> list[str]:
    """The title and "How this was produced"."""
    return [
        "# The paper's experiments through the bench",
        "",
        "Liu et al., *Research on Fault-Tolerant Synchronous Control of Dual Motors for Wire-Controlled "
        "Steering Based on Average Deviation Coupled Fuzzy PID*, Machines 2026, 14, 495, section 5, "
        "reproduced on this bench. Every cell is **ours (paper)**; ours = mean ± sample standard deviation "
        f"over {len(seeds)} seed(s).",
        "",
        "## How this was produced",
        "",
        f"- command: `{command}`",
        f"- commit: `{git_commit()}`",
        f"- runs: {choice_text}; {len(results)} runs, {wall_s:.0f} s wall in total"
        + (" (**smoke configuration: one seed, shortened durations; not a result**)" if smoke else ""),
        f"- seeds: {', '.join(map(str, seeds))}; per seed: {seeds_mod.describe()}",
        f"- date: {time.strftime('%Y-%m-%d %H:%M %Z')}",
        "- metrics: the definitions of docs/contracts.md (`emulator/metrics.py`, from each run's trace.csv): irms over "
        "0.02 s, peak mismatch within 0.2 s of the event, steady mismatch = RMS over the last 0.05 s before the "
        "next event (or the run's end), settling into a 5 % band (at least 0.05 A) around the mean of the last "
        "10 % of the run; 'not settled within the run' = outside that band at the end.",
        "- bench facts behind the numbers: Kt = 0.75 N m/A (psi_f 0.125 Wb, 4 pole pairs), vdc 150 V, "
        f"{_rate_text(results)}, every current loop designed for the same bandwidth target fs/20 at its "
        "sample rate fs (`controllers/design_targets.py`); the STSMC laws in the paper's explicit form unless "
        "marked implicit.",
        "- load transfer: in our bench the external load stays on each motor shaft (it is carried through the "
        "gears and the rack); the supervisor transfers the *current demand* along eq. 10, so the healthy motor "
        "ends up carrying both 10 N m. The paper sets the faulty motor's load to 0 and the healthy one's to 20 N m.",
        "- isolation `oracle` (the paper's): the injector tells the supervisor the fault tick; `detected`: the "
        "ECU's own open-switch detector (`controllers/diagnosis.py`) reports it.",
        "- faulted switch: S3 (upper switch of phase b) of motor 1; S1 would be latent at the 720 deg end "
        "position (theta_e = 0 there, phase a carries no current); the S1 case below shows what that does.",
        "",
    ]


def _experiment_lines(results: list[dict], exp) -> list[str]:
    """One experiment's table (Table 2/3 sync, or Table 4/5 fault with its detected and extra tables)."""
    lines = [f"## Table {exp.table} ({exp.key}): {exp.title}", ""]
    if exp.kind == "sync":
        lines += sync_table(results, exp.key)
        lines += [
            "",
            "Signed values: d = irms(motor 1) - irms(motor 2); peak = the d of largest |d| within "
            "0.2 s of the step; steady = RMS of d.",
            "",
        ]
        return lines
    lines += fault_table(results, exp.key) + [""]
    lines += _steering_lost_lines(results, exp.key)
    if select(results, exp.key, "detected", "pi"):
        oracle = means(fault_stats(results, exp.key, "main"))
        lines += [f"### Table {exp.table} with isolation = detected (oracle means in parentheses)", ""]
        lines += fault_table(results, exp.key, "detected", reference=oracle) + [""]
        lines += (
            [
                "Detection (nodes.json: ecu fault_tick, supervisor fault_tick; latency from the injected "
                "fault time):",
                "",
            ]
            + detection_table(results, exp.key)
            + [""]
        )
        lines += _flattery_lines(results, exp.key) + [""]
    extra_rows = [
        ("SADE-STSMC, S3 (main case)", "main", "sade-stsmc"),
        ("SADE-STSMC, S1 instead of S3", "switch", "sade-stsmc"),
        ("STSMC, explicit (main case)", "main", "stsmc"),
        ("STSMC, implicit", "implicit", "stsmc"),
        ("SADE-STSMC, implicit", "implicit", "sade-stsmc"),
        ("PI", "main", "pi"),
        ("H-inf", "main", "hinf"),
    ]
    lines += [f"### {exp.key}: faulted switch and STSMC discretisation (oracle isolation)", ""]
    return lines + _extra_table(results, exp.key, extra_rows) + [""]


def _claims_section(results: list[dict]) -> list[str]:
    """The paper's claims recomputed from our numbers, and their summary."""
    lines = [
        "## Claims of the paper, recomputed from our numbers",
        "",
        "Reduction = (|baseline| - |proposed|) / |baseline|, from the paper's table values and from our means. "
        "*held*: better in every comparison and beyond the seed spread; *partly*: better beyond the seed "
        "spread in some; *not held*: in none (a 'better' inside the seed spread is no evidence).",
        "",
    ]
    claims = build_claims(results)
    lines += claim_lines(claims, reasons_for(results))
    lines += ["### Summary", "", "| claim | verdict |", "|---|---|"]
    lines += [f"| {c.key}: {c.text} | {c.verdict} |" for c in claims] + [""]
    return lines


#: a final motor-angle error above this means the rack was not held: the steering was lost, deg
STEERING_LOST_DEG = 10.0


def _steering_lost_lines(results, experiment) -> list[str]:
    lost = []
    for group in ("main", "detected"):
        for c in CONTROLLERS:
            runs = select(results, experiment, group, c)
            bad = [r for r in runs if r["extras"]["final_angle_error_deg"] > STEERING_LOST_DEG]
            if bad:
                worst = max(r["extras"]["final_angle_error_deg"] for r in bad)
                lost.append(
                    f"{CONTROLLER_LABELS[c]} ({group}: {len(bad)}/{len(runs)} seeds, up to {worst:.0f} deg)"
                )
    if not lost:
        return [f"Steering held in every run (final motor-angle error <= {STEERING_LOST_DEG:g} deg).", ""]
    return [
        f"**Steering lost** (final motor-angle error > {STEERING_LOST_DEG:g} deg: the healthy motor did not take "
        f"the load and the rack was back-driven) with: {'; '.join(lost)}. Low peak currents of these runs mean "
        "the motor stopped carrying its load, not a better current loop.",
        "",
    ]


def _flattery_lines(results, experiment) -> list[str]:
    """How much the oracle's instant isolation flatters: detected minus oracle, per controller."""
    oracle = fault_stats(results, experiment, "main")
    det = fault_stats(results, experiment, "detected")
    lines = [
        "How much the oracle flatters (detected mean minus oracle mean; positive = the paper's oracle "
        "timing looks better than what the ECU achieves on its own):",
        "",
        "| controller | normal peak (A) | normal settling (s) | faulty peak (A) | faulty settling (s) |",
        "|---|---|---|---|---|",
    ]

    def diff(key, c):
        a, b = det[key][c].mean, oracle[key][c].mean
        if a is None or b is None:
            return "n/a (not settled in " + ("detected" if a is None else "oracle") + ")"
        return f"{a - b:+.3f}"

    for c in CONTROLLERS:
        lines.append(
            f"| {CONTROLLER_LABELS[c]} | {diff(('normal', 'peak_irms'), c)} | "
            f"{diff(('normal', 'settling_time'), c)} | {diff(('faulty', 'peak_irms'), c)} | "
            f"{diff(('faulty', 'settling_time'), c)} |"
        )
    return lines
