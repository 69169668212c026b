"""What a run reports per node: the records of nodes.json, the counters of a host, the plant's lateness CSV.

One builder per kind of run: threads and offline build their records here from the live objects;
processes read each node's own `--stats` file (`emulator.runner.processes`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

LATENESS_FILE = "tick_lateness_us.csv"


@dataclass
class NodeRecord:
    """One line of nodes.json."""

    name: str
    pid: int
    bus: str
    start_time: float = 0.0
    end_time: float = 0.0
    exit_status: int | None = None
    killed_on_purpose: bool = False
    stats: dict = field(default_factory=dict)

    def as_json(self) -> dict:
        out = {
            "name": self.name,
            "pid": self.pid,
            "bus": self.bus,
            "start_time": self.start_time,
            "end_time": self.end_time,
            "exit_status": self.exit_status,
            "killed_on_purpose": self.killed_on_purpose,
        }
        out.update(self.stats)
        return out


def host_stats(host) -> dict:
    """A host's counters and its logic's own, as one nodes.json entry's statistics."""
    out = host.stats.as_dict()
    out.update(host.logic.stats())
    return out


def offline_records(bench, start_time: float, end_time: float) -> list[NodeRecord]:
    """The records of an offline run (one process, no bus): one per node logic."""
    logics = [("plant", bench.plant), ("injector", bench.injector), *bench.nodes.items()]
    return [
        NodeRecord(
            name,
            os.getpid(),
            "offline",
            start_time=start_time,
            end_time=end_time,
            exit_status=0,
            killed_on_purpose=name in bench.control.killed,
            stats=logic.stats(),
        )
        for name, logic in logics
    ]


def write_lateness(
    out_dir: Path, lateness_us: list[float], command_age_ticks: list[int | None] | None = None
) -> Path:
    """The plant's per-tick lateness (us) and command age (ticks) as CSV, one row per tick, for histograms;
    `command_age_ticks[k]` is tick k's (empty where None: a motor had no duty frame yet, or no entry)."""
    path = Path(out_dir) / LATENESS_FILE
    ages = command_age_ticks or []
    with open(path, "w", encoding="ascii") as fh:
        fh.write("tick,lateness_us,command_age_ticks\n")
        for k, late in enumerate(lateness_us):
            age = ages[k] if k < len(ages) and ages[k] is not None else ""
            fh.write(f"{k},{late:.3f},{age}\n")
    return path
