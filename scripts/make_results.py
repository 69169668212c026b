"""Regenerate docs/results.md and its figures (docs/results/*.png) with one command:

    .venv/bin/python scripts/make_results.py [--seeds 5] [--work runs/paper-results] [--bench offline|lockstep]
        [--sensitivity-hz 1000] [--from-results]

It runs `sbw-hil paper` in full (every scenario x variant, N seeds, at the scenarios' default current-loop
rate) into the work directory (run directories, results.json; not committed) and writes the report to
docs/; then the same runs again with only `ecu.current_loop_hz` set to `--sensitivity-hz` (into
WORK-<HZ>hz; 0 = none) for the sensitivity table of the claims' verdicts.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


#: the figures the paper report writes into docs/results/ (replaced); every other file there belongs to
#: another script (the fault-time sweep, the loop-rate study, the detection campaigns) and is kept
PAPER_FIGURES = (
    "figure6_e1.png",
    "figure7_e2.png",
    "figure8_e3.png",
    "figure9_e4.png",
    "tuning_convergence.png",
)
#: the heading the sensitivity table goes before (right after the claims' summary)
SENSITIVITY_BEFORE = "\n## SADE tuning of the STSMC gains"
#: the paper report's last section; what follows it in results.md (the diagnosis campaign, the fault-time
#: sweep, the loop-rate study, the asymmetry and surge tables ...) comes from other scripts and is kept
PAPER_LAST_SECTION = "\n## Runs\n"


def keep_appendix(path: Path, old_text: str) -> None:
    """Append the sections of the previous results.md that follow the paper report's runs table."""
    start = old_text.find(PAPER_LAST_SECTION)
    if start < 0:
        return
    lines = old_text[start + len(PAPER_LAST_SECTION) :].splitlines(keepends=True)
    # the runs table (and blank lines around it) ends at the first other line: a marker or a heading
    cut = next((i for i, line in enumerate(lines) if line.strip() and not line.startswith("|")), None)
    if cut is None:
        return
    appendix = "".join(lines[cut:])
    path.write_text(path.read_text(encoding="utf-8").rstrip("\n") + "\n\n" + appendix, encoding="utf-8")


def insert_sensitivity(path: Path, work_dirs: list[Path]) -> None:
    """The claims' verdicts of every work directory's results.json (the default rate first), as a table
    right after the claims' summary of `path`."""
    import json

    from emulator.paper.sensitivity import sensitivity_lines

    result_sets = [json.loads((d / "results.json").read_text(encoding="utf-8"))["results"] for d in work_dirs]
    text = path.read_text(encoding="utf-8")
    at = text.find(SENSITIVITY_BEFORE)
    at = len(text) if at < 0 else at + 1
    path.write_text(
        text[:at] + "\n".join(sensitivity_lines(result_sets)) + "\n" + text[at:], encoding="utf-8"
    )


def main(argv: list[str] | None = None) -> int:
    from emulator.paper.pipeline import run_paper
    from emulator.paper.runs import BenchChoice

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--work", default=str(REPO / "runs" / "paper-results"))
    parser.add_argument(
        "--from-results",
        action="store_true",
        help="rewrite the report from WORK/results.json without running the bench again",
    )
    parser.add_argument(
        "--bench",
        choices=("offline", "lockstep"),
        default="offline",
        help="offline (default: `sbw-hil offline`, byte-equal to lockstep by test) or lockstep on the virtual bus",
    )
    parser.add_argument(
        "--sensitivity-hz",
        type=float,
        default=1000.0,
        help="also run everything at this current-loop rate for the sensitivity table (0 = no table)",
    )
    args = parser.parse_args(argv)
    docs = REPO / "docs"
    needed = [Path(args.work)] + ([sensitivity_dir(args)] if args.sensitivity_hz else [])
    missing = [str(d / "results.json") for d in needed if not (d / "results.json").exists()]
    if args.from_results and missing:  # before anything in docs/ is touched
        print(
            f"make_results: error: {missing[0]} does not exist (run without --from-results)", file=sys.stderr
        )
        return 2
    saved_text = (docs / "results.md").read_text(encoding="utf-8") if (docs / "results.md").exists() else ""
    for name in PAPER_FIGURES:
        (docs / "results" / name).unlink(missing_ok=True)
    command = "python scripts/make_results.py " + " ".join(
        map(shlex.quote, argv if argv is not None else sys.argv[1:])
    )
    if args.from_results:
        from emulator.paper.pipeline import write_outputs

        saved = (docs / "results.md").read_text(encoding="utf-8") if (docs / "results.md").exists() else ""
        command = next(
            (ln.split("`")[1] for ln in saved.splitlines() if ln.startswith("- command: `")), command
        )
        path = write_outputs(Path(args.work), docs, "results/", command)
        (docs / "report.md").replace(docs / "results.md")
        if args.sensitivity_hz:
            insert_sensitivity(docs / "results.md", [Path(args.work), sensitivity_dir(args)])
        keep_appendix(docs / "results.md", saved_text)
        print(f"rewrote {docs / 'results.md'} from {args.work}/results.json")
        return 0
    # offline by default: at the 20 kHz default rate lockstep on the virtual bus runs about 0.1x real time
    # (scripts/bench_bench.py --two-rate-only), offline about 0.3x, with the same bytes (tests/bench)
    choice = (
        BenchChoice(mode="offline", bus=None, clock="lockstep")
        if args.bench == "offline"
        else BenchChoice(mode="bus", bus="virtual", clock="lockstep")
    )
    if args.sensitivity_hz:
        run_paper(
            sensitivity_dir(args),
            replace(choice, overrides=(f"ecu.current_loop_hz={args.sensitivity_hz:g}",)),
            n_seeds=args.seeds,
            jobs=args.jobs,
            progress=sys.stderr.isatty(),
            command=command.strip(),
        )
    path = run_paper(
        Path(args.work),
        choice,
        n_seeds=args.seeds,
        jobs=args.jobs,
        progress=sys.stderr.isatty(),
        report_dir=docs,
        figure_prefix="results/",
        command=command.strip(),
    )
    (docs / "report.md").replace(docs / "results.md")
    if args.sensitivity_hz:
        insert_sensitivity(docs / "results.md", [Path(args.work), sensitivity_dir(args)])
    keep_appendix(docs / "results.md", saved_text)
    print(f"wrote {docs / 'results.md'} and {docs / 'results'}/*.png (from {path.parent})")
    return 0


def sensitivity_dir(args: argparse.Namespace) -> Path:
    """Where the sensitivity runs go: WORK-<HZ>hz beside the work directory."""
    work = Path(args.work)
    return work.with_name(f"{work.name}-{args.sensitivity_hz:g}hz")


if __name__ == "__main__":
    raise SystemExit(main())
