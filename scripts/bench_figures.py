#!/usr/bin/env python3
"""What the run report's five PNG figures cost, by part, each in a fresh process (medians of --repeat):
the matplotlib import (pyplot vs the object API the report uses), the report's `write_figures` on a
run directory, and what one figure's `tight_layout` would add to it.

    .venv/bin/python scripts/bench_figures.py [--repeat 5] [--run-dir DIR]

Without --run-dir, a 1 s demo is run offline first (figures off) into a temporary directory.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

IMPORT_PYPLOT = "import matplotlib; matplotlib.use('Agg'); import matplotlib.pyplot"
IMPORT_OBJECT_API = (
    "from matplotlib.figure import Figure; from matplotlib.backends.backend_agg import FigureCanvasAgg"
)

WRITE_FIGURES = """
import sys, time
from pathlib import Path
from emulator.report_figures import FigureData, write_figures
from emulator.run_dir import load_trace, read_scenario
run, out = Path(sys.argv[1]), Path(sys.argv[2])
data = FigureData.of(load_trace(run)[0], read_scenario(run))
t0 = time.perf_counter()
write_figures(out, data)
print(time.perf_counter() - t0)
"""

TIGHT_LAYOUT = """
import time
import numpy as np
from emulator.report_figures import _figure
fig, (ax,) = _figure(3.5)
t = np.linspace(0, 1, 1000)
ax.plot(t, np.sin(t), label="a")
ax.set(xlabel="t (s)", ylabel="RMS current (A)", title="title")
ax.legend()
t0 = time.perf_counter()
fig.tight_layout()
print(time.perf_counter() - t0)
"""


def _timed(code: str, *args: str) -> float:
    done = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, cwd=ROOT)
    if done.returncode != 0:
        raise SystemExit(f"bench_figures: {done.stderr.strip()[-400:]}")
    return float(done.stdout.strip().splitlines()[-1])


def _import_s(statement: str) -> float:
    return _timed(f"import time; t0 = time.perf_counter(); {statement}; print(time.perf_counter() - t0)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--run-dir", type=Path)
    args = parser.parse_args()
    scratch = Path(tempfile.mkdtemp(prefix="bench-figures-"))
    run_dir = args.run_dir
    if run_dir is None:
        run_dir = scratch / "demo"
        subprocess.run(
            [sys.executable, "-m", "emulator", "offline", "scenarios/demo.toml", "--out", str(run_dir),
             "--no-figures", "--quiet", "--set", "duration_s=1.0"],
            cwd=ROOT, check=True,
        )  # fmt: skip
    figures = scratch / "figures"
    figures.mkdir()

    def median(measure) -> float:
        return statistics.median(measure() for _ in range(args.repeat))

    print(f"import matplotlib.pyplot (Agg):       {median(lambda: _import_s(IMPORT_PYPLOT)):.3f} s")
    print(f"import Figure + FigureCanvasAgg:      {median(lambda: _import_s(IMPORT_OBJECT_API)):.3f} s")
    print(
        f"write_figures (5 figures, incl. import): "
        f"{median(lambda: _timed(WRITE_FIGURES, str(run_dir), str(figures))):.3f} s"
    )
    print(f"tight_layout of one figure (not done): {median(lambda: _timed(TIGHT_LAYOUT)):.3f} s")
    print(f"(medians of {args.repeat}; run directory {run_dir})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
