"""One bench run per (case, seed) and its metrics; the whole set in at most ``jobs`` processes.

Each run builds its scenario from the case's file (+ overrides, + the seed's noise and spread, + the smoke
duration), then runs it
- ``lockstep`` / ``realtime`` on a bus: :func:`emulator.runner.threads.run_threads` on a virtual bus with a
  channel of its own (``virtual``), or :func:`emulator.runner.processes.run_processes` (every node its own OS
  process: socketcan, udp_multicast; one run at a time, the bus is shared);
- ``offline`` (only on request): :class:`emulator.runner.offline.OfflineBench`, same trace, no bus.
The run directory is a normal one (trace.csv, can.log, metrics.json, nodes.json, scenario.toml,
report.md without figures); the summary this module returns is read back from those files.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib  # type: ignore[no-redef]

from emulator import scenario as scenario_mod
from emulator.paper.experiments import EXPERIMENTS, Case
from emulator.paper.seeds import seed_overrides
from emulator.protocol.bench import other_motor


@dataclass(frozen=True)
class BenchChoice:
    """How the runs are executed: ``mode`` "bus" or "offline"; ``bus`` a --bus SPEC (None = default);
    ``clock`` "lockstep" or "realtime"."""

    mode: str = "bus"
    bus: str | None = "virtual"
    clock: str = "lockstep"

    def describe(self) -> str:
        if self.mode == "offline":
            return "offline (`sbw-hil offline`: the same nodes and tick order, no bus)"
        return f"bench on bus `{self.bus}`, clock `{self.clock}`"


@dataclass(frozen=True)
class RunSpec:
    case: Case
    seed: int
    out_dir: str
    duration_s: float | None = None  # None = the scenario's

    @property
    def run_id(self) -> str:
        return f"{self.case.case_id}-s{self.seed}"


def build_scenario(
    case: Case, seed: int, duration_s: float | None = None, clock: str = "lockstep"
) -> scenario_mod.Scenario:
    """The case's scenario for ``seed``: file, case overrides, switch, duration, then noise and spread."""
    path = EXPERIMENTS[case.experiment].scenario
    raw = tomllib.loads(path.read_text(encoding="utf-8"))
    extra = list(case.overrides) + [f'clock="{clock}"']
    if duration_s is not None:
        extra.append(f"duration_s={float(duration_s)!r}")
    raw = scenario_mod.apply_overrides(raw, extra)
    if case.switch is not None:
        for fault in raw.get("faults", []):
            if fault.get("kind") == "gate_open":
                fault.pop("switches", None)
                fault["switch"] = case.switch
    base = scenario_mod.validate(raw, source=str(path))
    raw = scenario_mod.apply_overrides(raw, seed_overrides(seed, base.data))
    return scenario_mod.validate(raw, source=str(path))


def _free_channel(spec: RunSpec) -> str:
    return f"paper-{spec.run_id}-{os.getpid()}"


def run_one(spec: RunSpec, choice: BenchChoice) -> dict[str, Any]:
    """Run one (case, seed); returns its summary (also written as summary.json in the run directory)."""
    from emulator.report import write_report
    from emulator.runner import busspec
    from emulator.runner.processes import run_processes
    from emulator.runner.threads import run_threads

    scen = build_scenario(spec.case, spec.seed, spec.duration_s, choice.clock)
    out = Path(spec.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "scenario.toml").write_text(scen.to_toml(), encoding="utf-8")
    start = time.time()
    if choice.mode == "offline":
        from emulator.runner.offline import OfflineBench

        bench = OfflineBench(scen, out)
        bench.run()
        nodes = []
        for name, logic in [("plant", bench.plant), ("injector", bench.injector), *bench.nodes.items()]:
            rec = {"name": name, "pid": os.getpid(), "bus": "offline", "exit_status": 0}
            rec.update(logic.stats())
            nodes.append(rec)
        bus_text = "offline"
    else:
        bus = busspec.parse(choice.bus)
        if bus.interface == "virtual":
            bus = bus.with_channel(_free_channel(spec))
        runner = run_processes if bus.multiprocess else run_threads
        records = runner(scen, bus, choice.clock == "realtime", out)
        nodes = [r.as_json() for r in records]
        bus_text = str(bus)
    wall_s = time.time() - start
    (out / "nodes.json").write_text(json.dumps(nodes, indent=2) + "\n", encoding="utf-8")
    metrics = write_report(out, figures=False)
    summary = {
        "run_id": spec.run_id,
        "case": asdict(spec.case),
        "seed": spec.seed,
        "out_dir": str(out),
        "bus": bus_text,
        "wall_s": wall_s,
        "metrics": metrics,
        "detection": detection_of(nodes, scen.data),
        "extras": extras_of(out / "trace.csv", scen.data),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    return summary


def detection_of(nodes: list[dict], data: dict[str, Any]) -> dict[str, Any]:
    """Fault tick injected vs reported by the ECU and acted on by the supervisor (nodes.json), in s."""
    gate = [f for f in data["faults"] if f["kind"] == "gate_open"]
    if not gate:
        return {}
    fault = gate[0]
    tick_s = float(data["tick_s"])
    by_name = {n["name"]: n for n in nodes}
    ecu = by_name.get(f"ecu{int(fault['motor'])}", {})
    sup = by_name.get("supervisor", {})

    def latency(tick):
        return None if tick is None else tick * tick_s - fault["t"]

    return {
        "fault_t": fault["t"],
        "motor": int(fault["motor"]),
        "switches": fault["switches"],
        "ecu_fault_tick": ecu.get("fault_tick"),
        "supervisor_fault_tick": sup.get("fault_tick"),
        "ecu_latency_s": latency(ecu.get("fault_tick")),
        "supervisor_latency_s": latency(sup.get("fault_tick")),
        "other_ecu_fault_tick": by_name.get(f"ecu{other_motor(int(fault['motor']))}", {}).get("fault_tick"),
    }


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


def _worker(args):
    spec, choice = args
    try:
        return run_one(spec, choice)
    except EOFError:  # numba's on-disk cache read while another process rewrites it: once more
        return run_one(spec, choice)


def run_all(
    specs: list[RunSpec], choice: BenchChoice, jobs: int = 2, on_done: Callable[[dict], None] | None = None
) -> list[dict]:
    """Every spec, at most ``jobs`` at a time (separate processes); results in the order of ``specs``.

    On a shared bus (socketcan, udp_multicast) or with the realtime clock the runs go one at a time."""
    from emulator.runner import busspec

    if choice.mode != "offline" and (busspec.parse(choice.bus).multiprocess or choice.clock == "realtime"):
        jobs = 1
    results: dict[str, dict] = {}
    if jobs <= 1:
        for spec in specs:
            results[spec.run_id] = run_one(spec, choice)
            if on_done:
                on_done(results[spec.run_id])
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = [pool.submit(_worker, (spec, choice)) for spec in specs]
            for fut in as_completed(futures):
                res = fut.result()
                results[res["run_id"]] = res
                if on_done:
                    on_done(res)
    return [results[s.run_id] for s in specs]
