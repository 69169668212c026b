"""`sbw-hil tune SCENARIO.toml [--out FILE]`: SADE tuning of the STSMC gains (gamma, beta) for the
scenario's tick and STSMC discretisation, scipy DE on the same budget for comparison, a convergence figure,
and the tuned entry written to FILE (default: controllers/data/sade_stsmc_gains.json, the file the
``sade-stsmc`` current loop of every scenario reads; only the entry for this tick and discretisation
changes)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from emulator.commands._common import add_overrides_argument, load_scenario
from emulator.errors import UsageError


def add_arguments(parser) -> None:
    parser.add_argument(
        "scenario",
        metavar="SCENARIO.toml",
        help="scenario file (tick_s, [ecu] stsmc_discretisation, [inverter] vdc)",
    )
    add_overrides_argument(parser)
    parser.add_argument(
        "--out", metavar="FILE", help="gains file to update (default: the one sade-stsmc reads)"
    )
    parser.add_argument(
        "--report-dir",
        metavar="DIR",
        help="where tune.json, tune.md and convergence.png go (default runs/tune-<scenario name>)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--pop", type=int, default=30)
    parser.add_argument("--generations", type=int, default=50)
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary")


def run(args) -> int:
    from controllers.current_loops.sade_gains import GAINS_FILE
    from emulator.paper.tuning import convergence_figure, run_tuning, tuning_lines, write_gains

    if args.pop < 5 or args.generations < 1:
        raise UsageError("--pop must be >= 5 and --generations >= 1")
    scen = load_scenario(args.scenario, args.overrides)
    out = Path(args.out) if args.out else GAINS_FILE
    report_dir = Path(args.report_dir) if args.report_dir else Path("runs") / f"tune-{scen.name}"
    try:
        report_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot create {report_dir}: {exc.strerror}") from None
    record = run_tuning(
        scen.data,
        pop=args.pop,
        generations=args.generations,
        seed=args.seed,
        progress=not args.quiet and sys.stderr.isatty(),
    )
    write_gains(record, out)
    (report_dir / "tune.json").write_text(json.dumps(record, indent=1) + "\n", encoding="utf-8")
    convergence_figure(record, report_dir / "convergence.png")
    (report_dir / "tune.md").write_text(
        "\n".join(["# SADE tuning of the STSMC gains", ""] + tuning_lines(record, "convergence.png")) + "\n",
        encoding="utf-8",
    )
    if not args.quiet:
        s = record["sade"]
        print(
            f"gamma = {s['gamma']:.1f}, beta = {s['beta']:.6g} (J = {s['J']:.6f}, int|e| = {s['iae_a_s']:.5f} A s) "
            f"written to {out}; report: {report_dir / 'tune.md'}"
        )
    return 0
