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


#: docs/results/ figures that another script writes (scripts/make_sweep_results.py): kept
KEEP_FIGURES = ("fault_time_sweep.png",)
SWEEP_BEGIN, SWEEP_END = "<!-- fault-time-sweep:begin -->", "<!-- fault-time-sweep:end -->"


def keep_sweep_section(path: Path, old_text: str) -> None:
    """Append the fault-time sweep's section of the previous results.md (make_sweep_results.py's) again."""
    if SWEEP_BEGIN in old_text and SWEEP_END in old_text:
        section = old_text[old_text.index(SWEEP_BEGIN) : old_text.index(SWEEP_END) + len(SWEEP_END)]
        path.write_text(
            path.read_text(encoding="utf-8").rstrip("\n") + "\n\n" + section + "\n", encoding="utf-8"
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
    args = parser.parse_args(argv)
    docs = REPO / "docs"
    saved_text = (docs / "results.md").read_text(encoding="utf-8") if (docs / "results.md").exists() else ""
    for old in (docs / "results").glob("*.png"):
        if old.name not in KEEP_FIGURES:
            old.unlink()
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
        keep_sweep_section(docs / "results.md", saved_text)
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
    keep_sweep_section(docs / "results.md", saved_text)
    print(f"wrote {docs / 'results.md'} and {docs / 'results'}/*.png (from {path.parent})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
