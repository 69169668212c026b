"""The paper's four experiments as bench cases, and the numbers the paper publishes for them.

A *case* is one scenario file plus `--set` overrides (one controller or coupling variant, one isolation
mode, optionally another faulted switch or STSMC discretisation). Each case is run for every seed.

Groups of cases:
- ``main``: what the paper's Tables 2-5 hold (e1/e2: coupling none / pid / fuzzy-pid; e3/e4: current loop
  pi / stsmc / hinf / sade-stsmc with the paper's oracle isolation);
- ``detected``: e3/e4 with ``isolation = detected`` (the ECU's own open-switch detector);
- ``switch``: e3/e4 with S1 faulted instead of the scenario's S3 (the latent-fault check), SADE-STSMC;
- ``implicit``: e3/e4 STSMC and SADE-STSMC with the implicit (Brogliato et al.) discretisation, since
  the paper's explicit form chatters at a 1 kHz loop rate (the sensitivity column).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

SCENARIO_DIR = Path(__file__).resolve().parents[2] / "scenarios" / "paper"

COUPLING_LABELS = {"none": "Nonsynchronous control", "pid": "PID control", "fuzzy-pid": "Fuzzy-PID control"}
CONTROLLER_LABELS = {"pi": "PI", "stsmc": "STSMC", "hinf": "H-inf", "sade-stsmc": "SADE-STSMC"}
COUPLINGS = tuple(COUPLING_LABELS)
CONTROLLERS = tuple(CONTROLLER_LABELS)


@dataclass(frozen=True)
class Experiment:
    """key: e1..e4; table/figure: the paper's numbers; kind: "sync" (Tables 2-3) or "fault" (Tables 4-5)."""

    key: str
    scenario_file: str
    table: int
    figure: int
    title: str
    kind: str
    #: durations used by `--smoke` (s): long enough to contain every event of the scenario
    smoke_duration_s: float

    @property
    def scenario(self) -> Path:
        return SCENARIO_DIR / self.scenario_file


EXPERIMENTS: dict[str, Experiment] = {
    e.key: e
    for e in (
        Experiment(
            "e1",
            "e1_angle_step.toml",
            2,
            6,
            "Angle step, load steps 10 N m at 0.1 s and 20 N m at 0.5 s",
            "sync",
            0.6,
        ),
        Experiment(
            "e2",
            "e2_double_lane_change.toml",
            3,
            7,
            "ISO 3888-1 double lane change at 60 km/h, motor 1 with J, R, L x 0.75, same load steps",
            "sync",
            0.6,
        ),
        Experiment(
            "e3",
            "e3_fault_early.toml",
            4,
            8,
            "Open-switch fault early in the steering manoeuvre (0.15 s)",
            "fault",
            0.4,
        ),
        Experiment(
            "e4",
            "e4_fault_late.toml",
            5,
            9,
            "Open-switch fault near the end of the manoeuvre (0.2 s)",
            "fault",
            0.45,
        ),
    )
}


@dataclass(frozen=True)
class Case:
    """One scenario + overrides; ``variant`` is the coupling or controller name the tables index by."""

    experiment: str
    group: str
    variant: str
    overrides: tuple[str, ...] = ()
    #: faulted switch replacing the scenario's (None = as in the scenario file)
    switch: str | None = None

    @property
    def case_id(self) -> str:
        return f"{self.experiment}-{self.group}-{self.variant}"


def cases(groups: tuple[str, ...] = ("main", "detected", "switch", "implicit")) -> list[Case]:
    out: list[Case] = []
    for exp in EXPERIMENTS.values():
        if exp.kind == "sync":
            if "main" in groups:
                out += [Case(exp.key, "main", c, (f'coupling="{c}"',)) for c in COUPLINGS]
            continue
        if "main" in groups:
            out += [
                Case(exp.key, "main", c, (f'controller="{c}"', 'isolation="oracle"')) for c in CONTROLLERS
            ]
        if "detected" in groups:
            out += [
                Case(exp.key, "detected", c, (f'controller="{c}"', 'isolation="detected"'))
                for c in CONTROLLERS
            ]
        if "switch" in groups:
            out.append(
                Case(
                    exp.key,
                    "switch",
                    "sade-stsmc",
                    ('controller="sade-stsmc"', 'isolation="oracle"'),
                    switch="S1",
                )
            )
        if "implicit" in groups:
            out += [
                Case(
                    exp.key,
                    "implicit",
                    c,
                    (f'controller="{c}"', 'isolation="oracle"', 'ecu.stsmc_discretisation="implicit"'),
                )
                for c in ("stsmc", "sade-stsmc")
            ]
    return out


# ------------------------------------------------------------------------------ the paper's numbers
#: Tables 2 and 3: coupling -> (0.1 s peak, steady after it, 0.5 s peak, steady after it), A
PAPER_SYNC: dict[str, dict[str, tuple[float, float, float, float]]] = {
    "e1": {
        "none": (1.85, 0.03, -1.09, 0.15),
        "pid": (1.80, 0.02, -0.95, 0.08),
        "fuzzy-pid": (1.70, 0.01, -0.83, 0.05),
    },
    "e2": {
        "none": (1.25, 1.15, 1.40, 0.70),
        "pid": (0.90, 0.65, 0.95, 0.46),
        "fuzzy-pid": (0.65, 0.30, 0.68, 0.15),
    },
}
#: Tables 4 and 5: (motor role, metric) -> controller -> value (settling s, peak A)
PAPER_FAULT: dict[str, dict[tuple[str, str], dict[str, float]]] = {
    "e3": {
        ("normal", "settling_time"): {"pi": 1.4, "stsmc": 0.6, "hinf": 0.55, "sade-stsmc": 0.5},
        ("normal", "peak_irms"): {"pi": 39.75, "stsmc": 28.11, "hinf": 27.92, "sade-stsmc": 24.86},
        ("faulty", "settling_time"): {"pi": 1.4, "stsmc": 0.33, "hinf": 0.28, "sade-stsmc": 0.27},
        ("faulty", "peak_irms"): {"pi": 101.2, "stsmc": 37.83, "hinf": 32.15, "sade-stsmc": 27.89},
    },
    "e4": {
        ("normal", "settling_time"): {"pi": 1.0, "stsmc": 0.55, "hinf": 0.6, "sade-stsmc": 0.5},
        ("normal", "peak_irms"): {"pi": 36.7, "stsmc": 28.6, "hinf": 27.6, "sade-stsmc": 27.5},
        ("faulty", "settling_time"): {"pi": 1.0, "stsmc": 0.32, "hinf": 0.26, "sade-stsmc": 0.26},
        ("faulty", "peak_irms"): {"pi": 83.25, "stsmc": 32.36, "hinf": 42.8, "sade-stsmc": 24.53},
    },
}
