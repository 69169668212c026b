"""Tables 2-5 in the paper's layout from the per-seed run summaries; each cell "ours (paper)".

ours = mean +- sample standard deviation over the seeds (ddof = 1; "+- 0" with one seed). A seed whose
value is null (settling time: irms not inside its band at the end of the run) is left out of the mean and
counted in the cell; a cell with no value at all says why instead of staying empty.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from emulator.paper.experiments import (
    CONTROLLER_LABELS,
    CONTROLLERS,
    COUPLING_LABELS,
    COUPLINGS,
    PAPER_FAULT,
    PAPER_SYNC,
)

NOT_SETTLED = "not settled within the run"


@dataclass(frozen=True)
class Stat:
    """mean, std over the seeds that have a value; n values, n_null seeds without one."""

    mean: float | None
    std: float | None
    n: int
    n_null: int

    @classmethod
    def of(cls, values: Iterable[float | None]) -> Stat:
        values = list(values)
        real = [float(v) for v in values if v is not None]
        if not real:
            return cls(None, None, 0, len(values))
        mean = sum(real) / len(real)
        std = math.sqrt(sum((v - mean) ** 2 for v in real) / (len(real) - 1)) if len(real) > 1 else 0.0
        return cls(mean, std, len(real), len(values) - len(real))

    def text(self, digits: int = 2, null_reason: str = NOT_SETTLED) -> str:
        if self.mean is None:
            return null_reason + (f" ({self.n_null}/{self.n_null} seeds)" if self.n_null > 1 else "")
        out = f"{self.mean:.{digits}f} ± {self.std:.{digits}f}"
        if self.n_null:
            out += f" [{self.n_null}/{self.n + self.n_null} seeds {null_reason}]"
        return out


def cell(stat: Stat, paper: float | None, digits: int = 2) -> str:
    """ "ours (reference)"; "(n/a)" where the reference has no value (e.g. the oracle run never settled)."""
    ours = stat.text(digits)
    return f"{ours} ({paper:.4g})" if paper is not None else f"{ours} (n/a)"


def select(results: list[dict], experiment: str, group: str, variant: str) -> list[dict]:
    return [
        r
        for r in results
        if r["case"]["experiment"] == experiment
        and r["case"]["group"] == group
        and r["case"]["variant"] == variant
    ]


def _event(result: dict, kind: str, t0: float | None = None) -> dict | None:
    for ev in result["metrics"]["events"]:
        if ev["kind"] == kind and (t0 is None or abs(ev["t0"] - t0) < 1e-9):
            return ev
    return None


# ------------------------------------------------------------------------------------ Tables 2, 3
SYNC_COLUMNS = (
    "0.1 s load mutation",
    "Steady-state difference",
    "0.5 s load mutation",
    "Steady-state difference",
)
#: (event time s, metric) per column of Tables 2-3
SYNC_FIELDS = (
    (0.1, "peak_mismatch"),
    (0.1, "steady_mismatch"),
    (0.5, "peak_mismatch"),
    (0.5, "steady_mismatch"),
)


def sync_stats(results: list[dict], experiment: str, group: str = "main") -> dict[str, list[Stat]]:
    """coupling -> one Stat per column of the paper's Table 2/3."""
    out = {}
    for coupling in COUPLINGS:
        runs = select(results, experiment, group, coupling)
        out[coupling] = [
            Stat.of((_event(r, "load_step", t0) or {}).get(field) for r in runs) for t0, field in SYNC_FIELDS
        ]
    return out


def sync_table(results: list[dict], experiment: str) -> list[str]:
    stats = sync_stats(results, experiment)
    paper = PAPER_SYNC[experiment]
    lines = [
        "| Dual-motor current error (A) | " + " | ".join(SYNC_COLUMNS) + " |",
        "|---" * (len(SYNC_COLUMNS) + 1) + "|",
    ]
    for coupling in COUPLINGS:
        cells = [cell(s, p) for s, p in zip(stats[coupling], paper[coupling])]
        lines.append(f"| {COUPLING_LABELS[coupling]} | " + " | ".join(cells) + " |")
    return lines


# ------------------------------------------------------------------------------------ Tables 4, 5
FAULT_ROWS = (("settling_time", "Settling time (s)"), ("peak_irms", "Peak (A)"))
ROLES = ("normal", "faulty")


def fault_stats(
    results: list[dict], experiment: str, group: str = "main", controllers: Iterable[str] = CONTROLLERS
) -> dict[tuple[str, str], dict[str, Stat]]:
    """(role, metric) -> controller -> Stat."""
    out: dict[tuple[str, str], dict[str, Stat]] = {}
    for role in ROLES:
        for metric, _ in FAULT_ROWS:
            out[(role, metric)] = {
                c: Stat.of(
                    ((_event(r, "fault") or {}).get(role) or {}).get(metric)
                    for r in select(results, experiment, group, c)
                )
                for c in controllers
            }
    return out


def fault_table(
    results: list[dict],
    experiment: str,
    group: str = "main",
    reference: dict[tuple[str, str], dict[str, float]] | None = None,
) -> list[str]:
    """The paper's Table 4/5 layout; ``reference`` (default: the paper's numbers) goes in parentheses."""
    stats = fault_stats(results, experiment, group)
    ref = PAPER_FAULT[experiment] if reference is None else reference
    head = [f"Normal motor: {CONTROLLER_LABELS[c]}" for c in CONTROLLERS] + [
        f"Faulty motor: {CONTROLLER_LABELS[c]}" for c in CONTROLLERS
    ]
    lines = ["| Metric | " + " | ".join(head) + " |", "|---" * (len(head) + 1) + "|"]
    for metric, label in FAULT_ROWS:
        digits = 3 if metric == "settling_time" else 2
        cells = [
            cell(stats[(role, metric)][c], ref.get((role, metric), {}).get(c), digits)
            for role in ROLES
            for c in CONTROLLERS
        ]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def means(stats: dict[tuple[str, str], dict[str, Stat]]) -> dict[tuple[str, str], dict[str, float]]:
    return {k: {c: s.mean for c, s in v.items() if s.mean is not None} for k, v in stats.items()}


# ------------------------------------------------------------------------------ detection, extras
def detection_table(results: list[dict], experiment: str) -> list[str]:
    """Per controller with isolation = detected: ECU detection latency, supervisor reaction, false alarms."""
    lines = [
        "| controller | seeds detected | ECU detection latency (ms) | supervisor acts after (ms) | "
        "false alarms of the healthy ECU |",
        "|---|---|---|---|---|",
    ]
    for c in CONTROLLERS:
        runs = select(results, experiment, "detected", c)
        det = [r["detection"] for r in runs]
        ecu = Stat.of(None if d.get("ecu_latency_s") is None else 1e3 * d["ecu_latency_s"] for d in det)
        sup = Stat.of(
            None if d.get("supervisor_latency_s") is None else 1e3 * d["supervisor_latency_s"] for d in det
        )
        false = sum(1 for d in det if d.get("other_ecu_fault_tick") is not None)
        lines.append(
            f"| {CONTROLLER_LABELS[c]} | {ecu.n}/{len(runs)} | {ecu.text(1, 'not detected')} | "
            f"{sup.text(1, 'never')} | {false}/{len(runs)} |"
        )
    return lines


def extras_stats(results: list[dict], experiment: str, group: str, variant: str) -> dict[str, Stat]:
    runs = select(results, experiment, group, variant)
    keys = runs[0]["extras"].keys() if runs else ()
    return {k: Stat.of(r["extras"][k] for r in runs) for k in keys}
