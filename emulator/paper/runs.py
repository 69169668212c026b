"""The paper's runs as a campaign: one part per (experiment, group, variant) case, every seed, on the
campaign runner (Dask: a local cluster of worker processes, or an existing scheduler).

Each run's scenario is the case's file + its overrides (+ the faulted switch, + the smoke duration), then
the seed's sensor noise and motor parameter spread (:mod:`emulator.campaign.seeding`); it runs
- ``lockstep`` / ``realtime`` on a bus: every node a thread on a virtual bus with a channel of its own
  (``virtual``), or every node its own OS process (socketcan, udp_multicast: one run at a time, the bus
  is shared);
- ``offline`` (only on request): ``sbw-hil offline``, same trace, no bus.
The run directories are the campaign's, ``DIR/runs/<run_id>/`` (trace.csv, can.log, metrics.json,
nodes.json, scenario.toml, report.md without figures), beside ``DIR/results.csv``; the summary this
module returns per run is read back from those files.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib  # type: ignore[no-redef]

from emulator import scenario as scenario_mod
from emulator.campaign import spec as campaign_spec
from emulator.campaign.measures import detection_of
from emulator.errors import UsageError
from emulator.paper.experiments import EXPERIMENTS, Case


@dataclass(frozen=True)
class BenchChoice:
    """How the runs are executed: ``mode`` "bus" or "offline"; ``bus`` a --bus SPEC (None = default);
    ``clock`` "lockstep" or "realtime"; ``overrides``: `--set KEY=VALUE` items applied to every run
    before its case's own settings (e.g. ``ecu.current_loop_hz=1000``, the single-rate bench)."""

    mode: str = "bus"
    bus: str | None = "virtual"
    clock: str = "lockstep"
    overrides: tuple[str, ...] = ()

    def describe(self) -> str:
        if self.mode == "offline":
            text = "offline (`sbw-hil offline`: the same nodes and tick order, no bus)"
        else:
            text = f"bench on bus `{self.bus}`, clock `{self.clock}`"
        return text + (f", every run with `--set {' '.join(self.overrides)}`" if self.overrides else "")

    def settings(self) -> list[tuple[str, Any]]:
        """The overrides as dotted campaign settings."""
        return [_setting(item) for item in self.overrides]


def _setting(item: str) -> tuple[str, Any]:
    if "=" not in item:
        raise UsageError(f"--set expects KEY=VALUE, got {item!r}")
    key, value = item.split("=", 1)
    return key.strip(), scenario_mod.parse_value(value.strip())


def case_settings(case: Case, duration_s: float | None = None) -> list[tuple[str, Any]]:
    """The case as dotted campaign settings: its overrides, its faulted switch, the smoke duration."""
    settings = [_setting(item) for item in case.overrides]
    if case.switch is not None:
        settings.append(("faults.0.switch", case.switch))  # e3/e4 have one fault: the gate fault
    if duration_s is not None:
        settings.append(("duration_s", float(duration_s)))
    return settings


def build_scenario(
    case: Case, seed: int, duration_s: float | None = None, clock: str = "lockstep"
) -> scenario_mod.Scenario:
    """The case's scenario for ``seed`` (what the campaign runs for it)."""
    path = EXPERIMENTS[case.experiment].scenario
    raw = tomllib.loads(path.read_text(encoding="utf-8"))
    return campaign_spec.resolve(raw, case_settings(case, duration_s), seed, True, clock, str(path))


def paper_campaign(
    cases: list[Case], seeds: list[int], choice: BenchChoice, smoke: bool
) -> campaign_spec.Campaign:
    """The paper's set as a campaign (``campaigns/paper.toml`` is the same set as a file)."""
    parts = []
    for case in cases:
        duration = EXPERIMENTS[case.experiment].smoke_duration_s if smoke else None
        parts.append(
            campaign_spec.Part(
                name=case.case_id,
                base=EXPERIMENTS[case.experiment].scenario,
                fixed=tuple(choice.settings() + case_settings(case, duration)),
            )
        )
    return campaign_spec.Campaign(
        name="paper",
        parts=tuple(parts),
        seeds=tuple(seeds),
        mode="offline" if choice.mode == "offline" else "lockstep",
        bus=choice.bus or "virtual",
        clock=choice.clock,
        seed_spread=True,
    )


#: window at the end of a run over which the chattering measure is taken, s
CHATTER_WINDOW_S = 0.5


def extras_of(trace_path: Path, data: dict[str, Any]) -> dict[str, Any]:
    """Measures beyond the firm metrics (ours, stated in the report): chattering = RMS of the tick-to-tick
    change of each motor's true iq over the last CHATTER_WINDOW_S (A); final and worst motor-angle error
    (mean of both rotors vs the reference) over the run (deg)."""
    import numpy as np

    from emulator.metrics import read_trace

    tr = read_trace(trace_path)
    n = max(2, int(round(CHATTER_WINDOW_S / float(data["tick_s"]))))
    out: dict[str, Any] = {}
    for m in (1, 2):
        tail = tr[f"m{m}_iq"][-n:]
        out[f"chatter_m{m}_a"] = float(np.sqrt(np.mean(np.diff(tail) ** 2)))
    err = np.degrees(np.abs(tr["motor_angle_ref"] - 0.5 * (tr["m1_theta_m"] + tr["m2_theta_m"])))
    out["final_angle_error_deg"] = float(err[-1])
    half = len(err) // 2
    out["max_angle_error_late_deg"] = float(np.max(err[half:]))
    return out


def summary_of(case: Case, seed: int, record: dict[str, Any], run_dir: Path) -> dict[str, Any]:
    """One run's summary for the paper's tables, from its campaign record and run directory."""
    data = tomllib.loads((run_dir / "scenario.toml").read_text(encoding="utf-8"))
    nodes = json.loads((run_dir / "nodes.json").read_text(encoding="utf-8"))
    bus = next((n["bus"] for n in nodes if n["name"] == "plant"), "?")
    return {
        "run_id": f"{case.case_id}-s{seed}",
        "campaign_run_id": record["run_id"],
        "case": asdict(case),
        "seed": seed,
        "out_dir": str(run_dir),
        "bus": bus,
        "current_loop_hz": float(data["ecu"]["current_loop_hz"]),
        "tick_s": float(data["tick_s"]),
        "worker": record.get("worker"),
        "wall_s": record.get("wall_s", 0.0),
        "metrics": record["metrics"],
        "detection": detection_of(nodes, data),
        "extras": extras_of(run_dir / "trace.csv", data),
    }


def run_all(
    out_dir: Path,
    cases: list[Case],
    seeds: list[int],
    choice: BenchChoice,
    *,
    workers: int = 2,
    scheduler: str | None = None,
    smoke: bool = False,
    progress: bool = False,
) -> list[dict]:
    """Every case x seed through the campaign runner into ``out_dir`` (resumed when it holds some);
    summaries in case / seed order. A failed run ends the paper with one line naming it."""
    from emulator.campaign.driver import run_campaign
    from emulator.campaign.store import RunStore

    campaign = paper_campaign(cases, seeds, choice, smoke)
    if campaign.one_at_a_time:
        scheduler = None
    run_campaign(campaign, out_dir, scheduler=scheduler, workers=workers, progress=progress)
    store = RunStore(out_dir / "runs")
    plan = campaign_spec.expand(campaign)
    by_part = {case.case_id: case for case in cases}
    failed = [(run, store.record(run.run_id)) for run in plan if store.done(run.run_id) is None]
    if failed:
        run, rec = failed[0]
        reason = (rec or {}).get("reason", "no result")
        raise UsageError(
            f"{len(failed)} of {len(plan)} paper runs failed, first {run.part} seed {run.seed}: "
            f"{reason} (see {out_dir / 'results.csv'})"
        )
    return [
        summary_of(by_part[run.part], run.seed, store.done(run.run_id) or {}, store.path(run.run_id))
        for run in plan
    ]
