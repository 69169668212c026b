"""`sbw-hil tune SCENARIO.toml [SCENARIO.toml ...]`: SADE tuning of the STSMC gains (gamma, beta).

Default: on closed-loop fault runs of the offline bench (`emulator.paper.closed_loop_tuning`: each
candidate runs every scenario for every tuning seed; scipy DE on the same budget; held-out seeds; Tables 4/5
cells of STSMC vs SADE-STSMC), written to DIR/tune.json and DIR/tune.md; the gains file is not touched (the
summary line says how to use the gains: `--set ecu.stsmc_gamma=... --set ecu.stsmc_beta=...`).
`--open-loop`: the reduced objective of `controllers.tuning` (one scenario: its tick, discretisation and
link), whose entry goes to FILE (default: controllers/data/sade_stsmc_gains.json, the file the
``sade-stsmc`` current loop reads; only the entry for this tick and discretisation changes)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from emulator.commands._common import add_overrides_argument, load_scenario
from emulator.errors import UsageError


def add_arguments(parser) -> None:
    parser.add_argument(
        "scenarios",
        metavar="SCENARIO.toml",
        nargs="+",
        help="closed loop: the fault scenarios every candidate runs (e.g. the paper's e3 and e4); "
        "--open-loop: one scenario (tick_s, [ecu] stsmc_discretisation, [inverter] vdc)",
    )
    add_overrides_argument(parser)
    parser.add_argument(
        "--open-loop", action="store_true", help="tune on the reduced current-loop model instead (fast)"
    )
    parser.add_argument(
        "--out",
        metavar="FILE",
        help="gains file to update with the tuned entry (--open-loop default: the one sade-stsmc reads; "
        "closed loop: none unless given)",
    )
    parser.add_argument(
        "--report-dir",
        metavar="DIR",
        help="where tune.json and tune.md go (default runs/tune-<first scenario's name>)",
    )
    parser.add_argument("--seed", type=int, default=0, help="the tuners' random seed")
    parser.add_argument("--pop", type=int, help="population (default 30 open loop, 8 closed loop)")
    parser.add_argument("--generations", type=int, help="generations (default 50 open loop, 9 closed loop)")
    parser.add_argument(
        "--seeds", type=int, default=3, metavar="N", help="closed loop: tuning seeds 1..N (default 3)"
    )
    parser.add_argument(
        "--held-out-seeds",
        type=int,
        default=5,
        metavar="N",
        help="closed loop: held-out seeds 101..100+N for the comparison and the tables (default 5)",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=1.0,
        metavar="S",
        help="closed loop: length of each tuning run, s (default 1.0; the tables use the scenarios' own)",
    )
    parser.add_argument("--jobs", type=int, default=2, metavar="N", help="closed loop: worker processes")
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary")


def _report_dir(args, name: str) -> Path:
    report_dir = Path(args.report_dir) if args.report_dir else Path("runs") / f"tune-{name}"
    try:
        report_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot create {report_dir}: {exc.strerror}") from None
    return report_dir


def run(args) -> int:
    if args.open_loop:
        return _run_open_loop(args)
    return _run_closed_loop(args)


def _run_closed_loop(args) -> int:
    from emulator.paper.closed_loop_report import closed_loop_lines
    from emulator.paper.closed_loop_tuning import run_closed_loop_tuning

    pop = 8 if args.pop is None else args.pop
    generations = 9 if args.generations is None else args.generations
    setup, first = _closed_loop_setup(args, pop, generations)
    report_dir = _report_dir(args, first.name)
    per = len(setup.scenarios)
    total = per * (2 * pop * (generations + 1) * len(setup.seeds) + 6 * len(setup.held_out_seeds))
    bar = None
    if not args.quiet and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=total, unit="run", desc="SADE, scipy DE, held out", leave=False)
    try:
        record = run_closed_loop_tuning(
            setup,
            pop=pop,
            generations=generations,
            seed=args.seed,
            jobs=args.jobs,
            progress=bar.update if bar is not None else None,
        )
    finally:
        if bar is not None:
            bar.close()
    if args.out:  # the tuned gains as an entry of a gains file (the sade-stsmc law reads it from there)
        _write_closed_loop_gains(record, Path(args.out))
    # allow_nan=False: valid JSON (a run that ended early is null in the record, never inf)
    text = json.dumps(record, indent=1, allow_nan=False)
    (report_dir / "tune.json").write_text(text + "\n", encoding="utf-8")
    (report_dir / "tune.md").write_text("\n".join(closed_loop_lines(record)) + "\n", encoding="utf-8")
    if not args.quiet:
        g, j, held = record["sade"]["gains"], record["sade"]["J"], record["sade"]["J_held_out"]
        print(
            f"gamma = {g['gamma']:.1f}, beta = {g['beta']:.6g} (J = {_fmt(j)}, held out {_fmt(held)}); use: "
            f"--set ecu.stsmc_gamma={g['gamma']!r} --set ecu.stsmc_beta={g['beta']!r}; "
            f"report: {report_dir / 'tune.md'}"
        )
    return 0


def _fmt(value: float | None) -> str:
    return "n/a (runs ended early)" if value is None else f"{value:.5f}"


def _closed_loop_setup(args, pop: int, generations: int):
    """The checked closed-loop setup and the first scenario (every scenario loads first: one clear line,
    exit 2, before any run)."""
    from emulator.paper.closed_loop_tuning import ClosedLoopSetup

    if pop < 5 or generations < 1:
        raise UsageError("--pop must be >= 5 and --generations >= 1")
    if args.seeds < 1 or args.held_out_seeds < 2 or args.jobs < 1 or not args.duration > 0:
        raise UsageError("--seeds and --jobs must be >= 1, --held-out-seeds >= 2, --duration > 0")
    scenarios = [load_scenario(path, [*args.overrides, 'controller="sade-stsmc"']) for path in args.scenarios]
    for path, scen in zip(args.scenarios, scenarios):
        if not any(f.is_gate_fault and f.t_s < args.duration for f in scen.faults):
            raise UsageError(
                f"{path}: no gate_open fault within --duration {args.duration:g} s: closed-loop tuning "
                "judges the post-fault response"
            )
    setup = ClosedLoopSetup(
        scenarios=tuple(str(p) for p in args.scenarios),
        seeds=tuple(range(1, args.seeds + 1)),
        held_out_seeds=tuple(range(101, 101 + args.held_out_seeds)),
        duration_s=args.duration,
        overrides=tuple(args.overrides),
    )
    return setup, scenarios[0]


def _write_closed_loop_gains(record: dict, path: Path) -> None:
    from emulator.paper.tuning import write_gains_entry

    tuned = record["sade"]
    entry = {
        "tick_s": 1.0 / record["current_loop_hz"],
        "discretisation": record["discretisation"],
        **tuned["gains"],
        "J": tuned["J"],
        "objective": record["objective"],
        "scenarios": record["scenarios"],
        "bounds": record["bounds"],
    }
    write_gains_entry(entry, path)


def _run_open_loop(args) -> int:
    from controllers.current_loops.sade_gains import GAINS_FILE
    from emulator.paper.tuning import convergence_figure, run_tuning, tuning_lines, write_gains

    pop = 30 if args.pop is None else args.pop
    generations = 50 if args.generations is None else args.generations
    if pop < 5 or generations < 1:
        raise UsageError("--pop must be >= 5 and --generations >= 1")
    if len(args.scenarios) != 1:
        raise UsageError("--open-loop takes one scenario")
    scen = load_scenario(args.scenarios[0], args.overrides)
    out = Path(args.out) if args.out else GAINS_FILE
    report_dir = _report_dir(args, scen.name)
    record = run_tuning(
        scen.data,
        pop=pop,
        generations=generations,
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
