"""pytest plugin (entry point `pytest11`): the `sbw_bench` fixture, a whole bench on python-can's virtual bus.

    def test_handover_is_quick(sbw_bench):
        run = sbw_bench("scenarios/demo.toml", set=["duration_s=0.6"]).run()
        modes = run.signal("SUP_MotorCmd", "Mode")
        assert modes[-1][1] == 2                          # single-ECU2 after ECU1's fault

`sbw_bench(scenario, *, set=[], logic={}, external=[], faults=[])` returns a `Bench`:

- `logic={"supervisor": factory}` runs your own logic (a `emulator.nodes.base.NodeLogic`, built by
  `factory(scenario, protocol, control)`) in place of the bench's node;
- `external=["ecu2"]` leaves a node out: you run it yourself on `bench.open_bus()` (it must answer the
  plant's handshake with its `*_Hello` frame);
- `faults=[{"t": 0.3, "kind": "gate_open", "motor": 2, "switch": "S4"}]` adds to the scenario's faults.

`Bench.run()` (or `start()` then `wait()`) runs the bench in a background thread and returns a `RunResult`
with the trace, the metrics, nodes.json and every frame of can.log decoded. The fixture stops whatever
is still running at teardown.
"""

from __future__ import annotations

import itertools
import json
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

_channels = itertools.count()


@dataclass
class RunResult:
    run_dir: Path
    trace: dict
    metrics: dict
    nodes: list[dict]
    frames: list[tuple[float, str, dict]] = field(default_factory=list)  # (timestamp, message, signals)

    def node(self, name: str) -> dict:
        return next(n for n in self.nodes if n["name"] == name)

    def signal(self, message: str, signal: str) -> list[tuple[float, Any]]:
        """(timestamp, value) of one signal over the run, from can.log."""
        return [(ts, values[signal]) for ts, name, values in self.frames if name == message]


class Bench:
    def __init__(self, scenario, run_dir: Path, logic: dict, external: tuple[str, ...]) -> None:
        from emulator.protocol import Protocol
        from emulator.runner.busspec import BusSpec

        self.scenario = scenario
        self.run_dir = run_dir
        self.protocol = Protocol.load()
        self.bus_spec = BusSpec("virtual", f"sbw-pytest-{next(_channels)}")
        self._logic = logic
        self._external = external
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        self._records = None
        self._extra_buses: list = []

    def open_bus(self):
        """A python-can bus on this bench's virtual channel (for your own external node)."""
        bus = self.bus_spec.open()
        self._extra_buses.append(bus)
        return bus

    def start(self) -> Bench:
        from emulator.runner.threads import run_threads

        def body():
            try:
                self._records = run_threads(
                    self.scenario,
                    self.bus_spec,
                    self.scenario.clock == "realtime",
                    self.run_dir,
                    logic_factories=self._logic,
                    external=self._external,
                )
            except BaseException as exc:  # handed to the test in wait()
                self._error = exc

        (self.run_dir / "scenario.toml").write_text(self.scenario.to_toml(), encoding="utf-8")
        self._thread = threading.Thread(target=body, name="sbw-bench", daemon=True)
        self._thread.start()
        return self

    def wait(self, timeout_s: float = 300.0) -> RunResult:
        from emulator.commands._common import write_nodes
        from emulator.metrics import read_trace
        from emulator.nodes.canlog import read_log
        from emulator.outcome import from_nodes
        from emulator.protocol import ProtocolError
        from emulator.report import write_report

        assert self._thread is not None, "start() the bench first"
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            raise TimeoutError(f"the bench did not finish within {timeout_s} s")
        if self._error is not None:
            raise self._error
        records = [r.as_json() for r in self._records]
        write_nodes(self.run_dir, records)
        metrics = write_report(
            self.run_dir, figures=False, outcome=from_nodes(records, self.scenario.n_ticks)
        )
        frames = []
        for frame in read_log(self.run_dir / "can.log"):  # python-can's can.LogReader
            try:
                name, values = self.protocol.decode(frame.frame_id, frame.data)
            except ProtocolError:
                continue
            frames.append((frame.timestamp_s, name, values))
        nodes = json.loads((self.run_dir / "nodes.json").read_text(encoding="utf-8"))
        return RunResult(self.run_dir, read_trace(self.run_dir / "trace.csv"), metrics, nodes, frames)

    def run(self, timeout_s: float = 300.0) -> RunResult:
        return self.start().wait(timeout_s)

    def close(self) -> None:
        for bus in self._extra_buses:
            bus.shutdown()
        self._extra_buses.clear()


@pytest.fixture
def sbw_bench(tmp_path):
    """Factory fixture: `sbw_bench(scenario_path, set=[...], logic={...}, external=[...], faults=[...])`."""
    from emulator import scenario as scenario_mod

    made: list[Bench] = []

    def make(
        scenario_path: str | Path,
        *,
        set: list[str] = (),
        logic: dict[str, Callable] | None = None,
        external: list[str] = (),
        faults: list[dict] = (),
    ) -> Bench:
        raw = scenario_mod.tomllib.loads(Path(scenario_path).read_text(encoding="utf-8"))
        raw = scenario_mod.apply_overrides(raw, list(set))
        raw["faults"] = list(raw.get("faults", [])) + list(faults)
        scen = scenario_mod.validate(raw, source=str(scenario_path))
        run_dir = tmp_path / f"bench{len(made)}"
        run_dir.mkdir()
        bench = Bench(scen, run_dir, dict(logic or {}), tuple(external))
        made.append(bench)
        return bench

    yield make
    for bench in made:
        bench.close()
        if bench._thread is not None and bench._thread.is_alive():
            bench._thread.join(60)
