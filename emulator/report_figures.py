"""The run report's five PNG figures, drawn from a run's trace (matplotlib's object API on Agg, lazily).

matplotlib is imported here only, never by a node. `emulator.figure_process` draws them in a second
process; `emulator.report` in its own when asked to.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from emulator import metrics

MODE_NAMES = {0: "dual", 1: "single-ECU1", 2: "single-ECU2", 3: "safe stop"}

#: figure margins (fractions of the figure), fixed instead of `tight_layout`: the same look for these
#: figures (8 in wide, one or two axes, labels of known length) without a layout pass that draws every text
#: once more (measured: tight_layout took 0.42 s of the 2.0 s the five figures cost)
MARGINS = {"left": 0.085, "right": 0.985}
MARGIN_IN = {"bottom": 0.5, "top": 0.35, "top_untitled": 0.15}  # inches: the x label, the title
FIGURE_DPI = 110

#: the trace columns the figures draw (besides the RMS currents)
TRACE_COLUMNS = (
    "t",
    "mode",
    "motor_angle_ref",
    *(f"m{m}_{c}" for m in (1, 2) for c in ("iq", "iq_ref", "id", "theta_m", "fault", "ecu_fault")),
)


@dataclass(frozen=True)
class FigureData:
    """What the figures draw: the trace's `TRACE_COLUMNS`, the RMS phase currents per motor (A, moving
    window `metrics.RMS_WINDOW_S`) and the resolved scenario (its load steps and faults are marked)."""

    trace: dict[str, np.ndarray]
    irms: dict[int, np.ndarray]
    scenario: dict[str, Any]

    @classmethod
    def of(cls, trace: dict[str, np.ndarray], scenario: dict[str, Any]) -> FigureData:
        """The figures' data of a loaded trace (which has every column of `run_dir.REQUIRED_COLUMNS`)."""
        n_win = metrics.rms_window_ticks(metrics.RMS_WINDOW_S, float(scenario["tick_s"]))
        irms = {
            m: metrics.moving_irms(trace[f"m{m}_ia"], trace[f"m{m}_ib"], trace[f"m{m}_ic"], n_win)
            for m in (1, 2)
        }
        return cls({c: trace[c] for c in TRACE_COLUMNS}, irms, scenario)


def preload() -> None:
    """Import the part of matplotlib the figures use (0.2-0.3 s), e.g. while a run is still going."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: F401
    from matplotlib.figure import Figure  # noqa: F401


def _event_lines(ax, scenario: dict[str, Any]) -> None:
    for ev in metrics.events_of(scenario):
        ax.axvline(ev.t0, color="tab:red" if ev.kind == "fault" else "0.6", lw=0.8, ls="--")


def _figure(height_in: float, rows: int = 1, *, left: float = MARGINS["left"], title: bool = True):
    """A matplotlib Figure (object API on the Agg canvas: no pyplot state machine, nothing to close)
    with `rows` axes sharing x, and fixed margins."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, height_in), dpi=FIGURE_DPI)
    FigureCanvasAgg(fig)
    top = 1 - MARGIN_IN["top" if title else "top_untitled"] / height_in
    fig.subplots_adjust(
        left=left, right=MARGINS["right"], bottom=MARGIN_IN["bottom"] / height_in, top=top, hspace=0.12
    )
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    return fig, axes


def _rms_currents(data: FigureData):
    t, irms = data.trace["t"], data.irms
    fig, (ax,) = _figure(3.5)
    ax.plot(t, irms[1], label="motor 1")
    ax.plot(t, irms[2], label="motor 2")
    _event_lines(ax, data.scenario)
    ax.set(
        xlabel="t (s)",
        ylabel="RMS current (A)",
        title=f"RMS phase currents (window {metrics.RMS_WINDOW_S:g} s)",
    )
    ax.legend()
    return fig


def _mismatch(data: FigureData):
    t, irms = data.trace["t"], data.irms
    fig, (ax,) = _figure(3.0)
    ax.plot(t, irms[1] - irms[2], color="tab:purple")
    _event_lines(ax, data.scenario)
    ax.set(xlabel="t (s)", ylabel="d = irms1 - irms2 (A)", title="Current mismatch")
    return fig


def _iq_tracking(data: FigureData):
    trace = data.trace
    fig, axes = _figure(5.0, rows=2, title=False)
    for m, ax in zip((1, 2), axes):
        ax.plot(trace["t"], trace[f"m{m}_iq"], label="iq")
        ax.plot(trace["t"], trace[f"m{m}_iq_ref"], label="iq_ref", lw=0.8)
        ax.plot(trace["t"], trace[f"m{m}_id"], label="id", lw=0.8)
        _event_lines(ax, data.scenario)
        ax.set(ylabel=f"motor {m} (A)")
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("t (s)")
    return fig


def _motor_angle(data: FigureData):
    trace, t = data.trace, data.trace["t"]
    fig, (ax,) = _figure(3.5)
    ax.plot(t, np.degrees(trace["motor_angle_ref"]), label="reference", color="k", lw=1)
    ax.plot(t, np.degrees(trace["m1_theta_m"]), label="motor 1")
    ax.plot(t, np.degrees(trace["m2_theta_m"]), label="motor 2", ls="--")
    _event_lines(ax, data.scenario)
    ax.set(xlabel="t (s)", ylabel="motor angle (deg)", title="Motor angle vs reference")
    ax.legend()
    return fig


def _mode(data: FigureData):
    trace, t = data.trace, data.trace["t"]
    fig, (ax,) = _figure(2.8, left=0.125)  # room for the mode names as y tick labels
    ax.step(t, trace["mode"], where="post", label="mode")
    ax.step(t, trace["m1_fault"] * 0.9, where="post", label="m1 gate fault", lw=0.8)
    ax.step(t, trace["m2_fault"] * 0.8, where="post", label="m2 gate fault", lw=0.8)
    ax.step(t, trace["m1_ecu_fault"] * 0.7, where="post", label="ECU1 reports fault", lw=0.8, ls="--")
    ax.step(t, trace["m2_ecu_fault"] * 0.6, where="post", label="ECU2 reports fault", lw=0.8, ls="--")
    ax.set(
        xlabel="t (s)",
        yticks=[0, 1, 2, 3],
        yticklabels=[MODE_NAMES[i] for i in range(4)],
        title="Mode and faults",
    )
    ax.legend(fontsize=7, loc="center right")
    return fig


#: every figure, in the report's order: file name -> the function that draws it
FIGURES: dict[str, Callable[[FigureData], Any]] = {
    "rms_currents.png": _rms_currents,
    "mismatch.png": _mismatch,
    "iq_tracking.png": _iq_tracking,
    "motor_angle.png": _motor_angle,
    "mode.png": _mode,
}


def write_figures(run_dir: Path, data: FigureData, names: tuple[str, ...] = tuple(FIGURES)) -> list[str]:
    """Draw the figures `names` (default: all, see `FIGURES`) into `run_dir`; their names, in order."""
    for name in names:
        FIGURES[name](data).savefig(run_dir / name, dpi=FIGURE_DPI)
    return list(names)
