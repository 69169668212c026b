"""`sbw-hil paper` end to end: runs, tables, claims, tuning comparison, figures, report."""

from __future__ import annotations

import json
import shlex
import sys
import time
from pathlib import Path

from emulator.paper.experiments import EXPERIMENTS, cases
from emulator.paper.runs import BenchChoice, run_all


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
    scheduler: str | None = None,
) -> Path:
    """Run everything into ``out_dir`` on the campaign runner (``jobs`` local Dask workers, or the workers
    of ``scheduler``); write report.md (and its figures) into ``report_dir`` (default ``out_dir``),
    figures referenced as ``figure_prefix + name``. Returns the report path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    seeds = [1] if smoke else list(range(1, n_seeds + 1))
    start = time.time()
    results = run_all(
        out_dir, cases(), seeds, choice, workers=jobs, scheduler=scheduler, smoke=smoke, progress=progress
    )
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
