"""Regenerate docs/results.md and its figures (docs/results/*.png) with one command:

    .venv/bin/python scripts/make_results.py [--seeds 5] [--work runs/paper-results]

It runs `sbw-hil paper` in full (every scenario x variant, lockstep bench on the virtual bus, N seeds) into
the work directory (run directories, results.json; not committed) and writes the report to docs/.
"""

from __future__ import annotations

import argparse
import shlex
import sys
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
    args = parser.parse_args(argv)
    docs = REPO / "docs"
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
        keep_appendix(docs / "results.md", saved_text)
        print(f"rewrote {docs / 'results.md'} from {args.work}/results.json")
        return 0
    path = run_paper(
        Path(args.work),
        BenchChoice(mode="bus", bus="virtual", clock="lockstep"),
        n_seeds=args.seeds,
        jobs=args.jobs,
        progress=sys.stderr.isatty(),
        report_dir=docs,
        figure_prefix="results/",
        command=command.strip(),
    )
    (docs / "report.md").replace(docs / "results.md")
    keep_appendix(docs / "results.md", saved_text)
    print(f"wrote {docs / 'results.md'} and {docs / 'results'}/*.png (from {path.parent})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
