"""`sbw-hil paper` end to end: runs, tables, claims, tuning comparison, figures, report."""

from __future__ import annotations

import json
import shlex
import sys
import time
from pathlib import Path

from emulator.paper.experiments import EXPERIMENTS, cases
from emulator.paper.runs import BenchChoice, RunSpec, run_all


def plan(out_dir: Path, n_seeds: int, smoke: bool) -> list[RunSpec]:
    seeds = [1] if smoke else list(range(1, n_seeds + 1))
    specs = []
    for case in cases():
        duration = EXPERIMENTS[case.experiment].smoke_duration_s if smoke else None
        for seed in seeds:
            specs.append(RunSpec(case, seed, str(out_dir / "runs" / case.case_id / f"seed{seed}"), duration))
    return specs


def run_paper(
    out_dir: Path,
    choice: BenchChoice,
    n_seeds: int = 5,
    smoke: bool = False,
    jobs: int = 2,
    progress: bool = False,
    report_dir: Path | None = None,
    figure_prefix: str = "",
    command: str | None = None,
) -> Path:
    """Run everything into ``out_dir``; write report.md (and its figures) into ``report_dir`` (default
    ``out_dir``), figures referenced as ``figure_prefix + name``. Returns the report path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    specs = plan(out_dir, n_seeds, smoke)
    start = time.time()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(specs), unit="run", desc="paper")
    results = run_all(specs, choice, jobs=jobs, on_done=(lambda r: bar.update(1)) if bar else None)
    if bar is not None:
        bar.close()
    wall = time.time() - start
    (out_dir / "results.json").write_text(
        json.dumps(
            {"wall_s": wall, "smoke": smoke, "choice": choice.describe(), "results": results}, indent=1
        )
        + "\n",
        encoding="utf-8",
    )
    return write_outputs(
        out_dir, report_dir, figure_prefix, command or " ".join(["sbw-hil", *map(shlex.quote, sys.argv[1:])])
    )


def write_outputs(
    out_dir: Path, report_dir: Path | None = None, figure_prefix: str = "", command: str = ""
) -> Path:
    """Tables, claims, tuning comparison, figures and report.md from ``out_dir/results.json`` (no rerun)."""
    from emulator import scenario as scenario_mod
    from emulator.paper import report
    from emulator.paper.figures import write_figures
    from emulator.paper.tuning import convergence_figure, run_tuning

    report_dir = report_dir or out_dir
    fig_dir = report_dir / figure_prefix if figure_prefix else report_dir
    saved = json.loads((out_dir / "results.json").read_text(encoding="utf-8"))
    results = saved["results"]
    tuning = run_tuning(scenario_mod.load(EXPERIMENTS["e3"].scenario).data)
    (out_dir / "tuning.json").write_text(json.dumps(tuning, indent=1) + "\n", encoding="utf-8")
    figures = write_figures(results, fig_dir)
    convergence_figure(tuning, fig_dir / "tuning_convergence.png")
    seeds = sorted({r["seed"] for r in results})
    return report.write(
        report_dir,
        results,
        command=command,
        choice_text=saved["choice"],
        seeds=seeds,
        smoke=saved["smoke"],
        wall_s=saved["wall_s"],
        tuning=tuning,
        figures=figures,
        figure_prefix=figure_prefix,
        tuning_figure="tuning_convergence.png",
    )
