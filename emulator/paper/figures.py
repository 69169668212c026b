"""Figures in the style of the paper's Figures 6-9, from the first seed's traces (matplotlib, lazy).

- Figures 6-7 (sync experiments): (a)-(c) RMS currents of both motors per coupling, (d) the mismatch
  d = irms1 - irms2 of all three couplings;
- Figures 8-9 (fault experiments): (a) the normal motor's, (b) the faulty motor's RMS current per current
  loop, oracle isolation; the detected-isolation runs dashed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from emulator import metrics
from emulator.paper.experiments import CONTROLLER_LABELS, CONTROLLERS, COUPLING_LABELS, COUPLINGS, EXPERIMENTS
from emulator.paper.tables import select
from emulator.protocol.bench import other_motor

DPI = 80


def _irms(run_dir: str) -> tuple[np.ndarray, dict[int, np.ndarray]]:
    tr = metrics.read_trace(Path(run_dir) / "trace.csv")
    tick = float(tr["t"][1] - tr["t"][0]) if len(tr["t"]) > 1 else 1e-3
    n = metrics.rms_window_ticks(metrics.RMS_WINDOW_S, tick)
    return tr["t"], {
        m: metrics.moving_irms(tr[f"m{m}_ia"], tr[f"m{m}_ib"], tr[f"m{m}_ic"], n) for m in (1, 2)
    }


def _first(results, experiment, group, variant):
    runs = sorted(select(results, experiment, group, variant), key=lambda r: r["seed"])
    return runs[0] if runs else None


def _marks(ax, result) -> None:
    for ev in result["metrics"]["events"]:
        ax.axvline(ev["t0"], color="tab:red" if ev["kind"] == "fault" else "0.6", lw=0.7, ls="--")


def write_figures(results: list[dict], out_dir: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    made = []
    for exp in EXPERIMENTS.values():
        name = f"figure{exp.figure}_{exp.key}.png"
        if exp.kind == "sync":
            runs = {c: _first(results, exp.key, "main", c) for c in COUPLINGS}
            if not all(runs.values()):
                continue
            fig, axes = plt.subplots(2, 2, figsize=(9, 5.5), sharex=True)
            flat = axes.ravel()
            for ax, (letter, c) in zip(flat, zip("abc", COUPLINGS)):
                t, irms = _irms(runs[c]["out_dir"])
                ax.plot(t, irms[1], label="motor 1", lw=1)
                ax.plot(t, irms[2], label="motor 2", lw=1, ls="--")
                _marks(ax, runs[c])
                ax.set_title(f"({letter}) {COUPLING_LABELS[c]}", fontsize=9)
                ax.set_ylabel("RMS current (A)", fontsize=8)
                ax.legend(fontsize=7)
            for c in COUPLINGS:
                t, irms = _irms(runs[c]["out_dir"])
                flat[3].plot(t, irms[1] - irms[2], label=COUPLING_LABELS[c], lw=1)
            _marks(flat[3], runs["none"])
            flat[3].set_title("(d) synchronisation error d = irms1 - irms2", fontsize=9)
            flat[3].set_ylabel("d (A)", fontsize=8)
            flat[3].legend(fontsize=7)
            for ax in axes[1]:
                ax.set_xlabel("t (s)", fontsize=8)
            fig.suptitle(f"Figure {exp.figure} (ours, seed {runs['none']['seed']}): {exp.title}", fontsize=9)
        else:
            runs = {c: _first(results, exp.key, "main", c) for c in CONTROLLERS}
            if not all(runs.values()):
                continue
            fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), sharex=True)
            for ax, role, letter in zip(axes, ("normal", "faulty"), "ab"):
                for i, c in enumerate(CONTROLLERS):
                    colour = f"C{i}"
                    motor = (
                        runs[c]["detection"]["motor"]
                        if role == "faulty"
                        else other_motor(runs[c]["detection"]["motor"])
                    )
                    t, irms = _irms(runs[c]["out_dir"])
                    ax.plot(t, irms[motor], color=colour, lw=1, label=f"{CONTROLLER_LABELS[c]} (oracle)")
                    det = _first(results, exp.key, "detected", c)
                    if det is not None:
                        t, irms = _irms(det["out_dir"])
                        ax.plot(
                            t,
                            irms[motor],
                            color=colour,
                            lw=0.8,
                            ls=":",
                            label=f"{CONTROLLER_LABELS[c]} (detected)",
                        )
                _marks(ax, runs["pi"])
                ax.set_title(f"({letter}) {role} motor", fontsize=9)
                ax.set_xlabel("t (s)", fontsize=8)
                ax.set_ylabel("RMS current (A)", fontsize=8)
            axes[1].legend(fontsize=6, ncol=2)
            fig.suptitle(f"Figure {exp.figure} (ours, seed {runs['pi']['seed']}): {exp.title}", fontsize=9)
        fig.tight_layout()
        fig.savefig(out_dir / name, dpi=DPI)
        plt.close(fig)
        made.append(name)
    return made
