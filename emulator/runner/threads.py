"""Every node a thread of this process, each on its own python-can bus instance (`virtual`, `local`)."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

from emulator.errors import UsageError
from emulator.protocol.bench import HELLO_OF
from emulator.runner.buslayout import BusLayout
from emulator.runner.busspec import BusSpec
from emulator.runner.fault_schedule import FaultSchedule
from emulator.runner.interrupt import Interrupt
from emulator.runner.onecpu import OneCpu
from emulator.runner.progress import Progress
from emulator.runner.records import NodeRecord, host_stats
from emulator.runner.segments import segment_channel, segment_nodes
from emulator.runner.warm_up import warm_up
from emulator.scenario import Scenario

#: the recorder's bus (`local`) is not woken by frames: it looks every RECORDER_POLL_S (s) and logs what
#: came, instead of being woken for each of the 80,000 io frames per second of a 20 kHz current loop
RECORDER_POLL_S = 0.002


class ThreadNodeControl:
    """Node faults for threads (a `NodeControl`): realtime: a killed host stops at once, a frozen host
    sleeps, when the injector asks. Lockstep: the victim's own host acts at its own tick from the fault
    schedule (`NodeHost`), so here a kill is only recorded and a freeze is nothing."""

    def __init__(self, realtime: bool = True) -> None:
        self.hosts: dict = {}
        self.killed: set[str] = set()
        self.realtime = realtime

    def kill(self, node: str) -> None:
        host = self.hosts.get(node)
        if host is not None:
            if self.realtime:
                host.kill()
            self.killed.add(node)

    def freeze(self, node: str, duration_s: float) -> None:
        host = self.hosts.get(node)
        if host is not None and self.realtime:
            host.freeze(duration_s)


def run_threads(
    scenario: Scenario,
    bus: BusSpec,
    realtime: bool,
    out_dir: Path,
    progress: bool = False,
    *,
    logic_factories: dict | None = None,
    external: tuple[str, ...] = (),
    io_bus: BusSpec | None = None,
    logs: tuple[Path, ...] = (),
    interrupt: Interrupt | None = None,
) -> list[NodeRecord]:
    """Every node a thread of this process. `logic_factories` (node name -> callable(scenario, proto,
    control) -> NodeLogic) replaces a node's logic with the user's own; `external` nodes are not started
    here (the user runs them on the same bus and they answer the plant's handshake themselves).
    `io_bus`: the io segment's own bus (`--io-bus`); `logs`: extra logs of every frame (`--log`).
    `interrupt` (set by a signal) stops every node as at the end of a run: files closed, records returned."""
    layout = BusLayout(bus, io_bus)
    bench = _ThreadBench(scenario, layout, realtime, out_dir, logic_factories or {}, external, tuple(logs))
    try:
        bench.run(progress, interrupt)
    finally:
        bench.close()
    return bench.records()


class _ThreadBench:
    """The threads of one run: the recorder, the gateway (frame faults), the node hosts, the plant."""

    def __init__(
        self,
        scenario: Scenario,
        layout: BusLayout,
        realtime: bool,
        out_dir: Path,
        factories: dict,
        external: tuple[str, ...],
        logs: tuple[Path, ...] = (),
    ) -> None:
        from emulator.nodes.factory import build_logic
        from emulator.nodes.gateway import Gateway
        from emulator.nodes.recorder import Recorder
        from emulator.protocol import Protocol
        from emulator.runner.clock import PlantHost
        from emulator.runner.host import plant_receive_ids

        self.scenario = scenario
        self.realtime = realtime
        self.layout = layout
        self.bus = bus = layout.control
        self.logs = logs
        self.proto = Protocol.load()  # immutable lookups and codecs; E2E state lives in senders/receivers
        self.segments = segment_nodes(scenario, two_buses=layout.io is not None)
        self.control = ThreadNodeControl(realtime)
        self.schedule = FaultSchedule.from_scenario(self.proto, scenario)
        self.stop = threading.Event()
        self._records: dict[str, NodeRecord] = {}
        self._buses: list = []
        self.errors: dict[str, BaseException] = {}
        self.bench_ids = [m.frame_id for m in self.proto.specs()]
        #: lockstep: a host's sends wake their receivers when it blocks (`emulator.runner.localbus`)
        self._defer = not realtime
        #: lockstep: every bench thread on one CPU, unless the scenario says not, and under SCHED_BATCH
        #: (`emulator.runner.onecpu`)
        self.one_cpu = OneCpu(enabled=not realtime and scenario.bench.lockstep_one_cpu, batch=not realtime)
        self.recorder = Recorder(
            self._open(layout, poll_s=RECORDER_POLL_S),
            out_dir / "can.log",
            channel_name=bus.channel,
            extra_logs=logs,
            known_ids=frozenset(self.bench_ids),
        )
        self._records["recorder"] = NodeRecord("recorder", os.getpid(), str(layout))
        self.gateway = None
        if self.segments:
            main_bus = self._open(bus, defer_wake=self._defer)
            segment_buses = {
                node: self._open(segment_channel(bus, node), defer_wake=self._defer) for node in self.segments
            }
            self.gateway = Gateway(self.proto, scenario, main_bus, segment_buses, stop_event=self.stop)
            self._records["gateway"] = NodeRecord("gateway", os.getpid(), str(bus))
        self.hosts = self._node_hosts(realtime, factories, external)
        self.control.hosts = self.hosts
        plant_spec = self._spec_of("plant")
        self.plant_logic = build_logic("plant", scenario, self.proto, out_dir=out_dir)
        hellos = [HELLO_OF[n] for n in (*self.hosts, *external)]
        self.plant = PlantHost(
            self.plant_logic,
            self._open(plant_spec, plant_receive_ids(self.plant_logic, hellos), defer_wake=self._defer),
            realtime=realtime,
            lockstep_timeout_s=2 * scenario.bench.lockstep_timeout_s,
            n_ticks=scenario.n_ticks,
            tick_s=scenario.tick_s,
            expected_hellos=hellos,
            stop_event=self.stop,
            schedule=self.schedule,
            slip_after_s=scenario.realtime_slip_after_s,
        )
        self._records["plant"] = NodeRecord("plant", os.getpid(), str(plant_spec))

    def _open(self, spec: BusSpec | BusLayout, receive_ids=None, **wake):
        """`receive_ids`: what the bus delivers (a node's inputs); None for the recorder and gateway.
        `wake`: `defer_wake` / `poll_s` of `BusSpec.open`."""
        if isinstance(spec, BusLayout):
            opened = spec.open(self.proto, receive_ids=receive_ids, bench_ids=self.bench_ids, **wake)
        else:
            opened = spec.open(receive_ids=receive_ids, bench_ids=self.bench_ids, **wake)
        self._buses.append(opened)
        return opened

    def _spec_of(self, name: str) -> BusLayout:
        """The node's buses: its own segment of the control bus if a frame fault targets it."""
        if name in self.segments:
            return self.layout.with_control(segment_channel(self.bus, name))
        return self.layout

    def _node_hosts(self, realtime: bool, factories: dict, external: tuple[str, ...]) -> dict:
        from emulator.nodes.factory import build_logic
        from emulator.runner.host import NodeHost, node_receive_ids

        hosts = {}
        for name in ("injector", "ecu1", "ecu2", "supervisor"):
            if name in external:
                continue
            spec = self._spec_of(name)
            if name in factories:
                logic = factories[name](self.scenario, self.proto, self.control)
            else:
                logic = build_logic(name, self.scenario, self.proto, control=self.control)
            hosts[name] = NodeHost(
                logic,
                self._open(spec, node_receive_ids(logic), defer_wake=self._defer),
                realtime=realtime,
                lockstep_timeout_s=self.scenario.bench.lockstep_timeout_s,
                stop_event=self.stop,
                hello_name=HELLO_OF[name],
                schedule=self.schedule,
                node_name=name,
            )
            self._records[name] = NodeRecord(name, os.getpid(), str(spec))
        return hosts

    def _thread(self, name: str, fn) -> threading.Thread:
        def body():
            self.one_cpu.place_current_thread()
            self._records[name].start_time = time.time()
            try:
                fn()
            except BaseException as exc:  # reported in nodes.json and the exit status
                self.errors[name] = exc
                self.stop.set()
            self._records[name].end_time = time.time()

        return threading.Thread(target=body, name=name, daemon=True)

    def run(self, progress: bool, interrupt: Interrupt | None = None) -> None:
        if self.realtime:  # as a realtime node process does before its handshake (emulator.runner.warm_up)
            warm_up(self.scenario)
            self.plant_logic.start_trace_writer()
        recorder_thread = self._thread("recorder", self.recorder.run)
        others = [self._thread(name, host.run) for name, host in self.hosts.items()]
        if self.gateway is not None:
            others.append(self._thread("gateway", self.gateway.run))
        plant_thread = self._thread("plant", self.plant.run)
        for th in (recorder_thread, *others):
            th.start()
        plant_thread.start()
        try:
            _wait_with_progress(
                plant_thread, self.plant_logic, self.scenario, progress, interrupt, self.stop, self.one_cpu
            )
        except KeyboardInterrupt:
            self.stop.set()
            plant_thread.join()
            raise
        finally:
            self.stop.set()
            for th in others:
                th.join(timeout=10)
            self.recorder.stop()
            # no timeout: the recorder writes its deferred logs (MF4) now, a finite job that can take longer
            # than closing_time_s on a loaded machine; returning before it ends reported a complete run
            # whose MF4 file was still empty
            recorder_thread.join()
        self._raise_first_error()

    def close(self) -> None:
        for opened in self._buses:
            opened.shutdown()

    def _raise_first_error(self) -> None:
        for name, exc in self.errors.items():
            if not isinstance(exc, UsageError) or name == "plant":
                self._records.setdefault(name, NodeRecord(name, os.getpid(), str(self.bus))).stats[
                    "error"
                ] = repr(exc)
        first = next((e for n, e in self.errors.items() if n != "plant"), self.errors.get("plant"))
        if isinstance(first, UsageError):
            raise first
        if first is not None and "plant" in self.errors:
            raise RuntimeError(f"a bench thread failed: {first!r}") from first

    def records(self) -> list[NodeRecord]:
        for name, host in [*self.hosts.items(), ("plant", self.plant)]:
            rec = self._records[name]
            rec.stats = host_stats(host)
            if name == "plant":
                rec.stats["lockstep_cpu"] = self.one_cpu.report()
            rec.killed_on_purpose = name in self.control.killed
            rec.exit_status = 1 if name in self.errors or host.stats.handler_errors else 0
            if name in self.errors:
                rec.stats["error"] = repr(self.errors[name])
        self._records["recorder"].stats = self.recorder.stats()
        self._records["recorder"].exit_status = 1 if "recorder" in self.errors else 0
        if self.gateway is not None:
            self._records["gateway"].stats = self.gateway.stats()
            self._records["gateway"].exit_status = 1 if "gateway" in self.errors else 0
        order = [*self.hosts, "plant", "recorder", "gateway"]
        return sorted(
            self._records.values(), key=lambda r: order.index(r.name) if r.name in order else len(order)
        )


def _wait_with_progress(
    thread: threading.Thread,
    plant_logic,
    scenario: Scenario,
    progress: bool,
    interrupt: Interrupt | None,
    stop: threading.Event,
    one_cpu: OneCpu,
) -> None:
    bar = Progress(scenario.n_ticks, scenario.tick_s, enabled=progress)
    try:
        while thread.is_alive():
            thread.join(timeout=0.2)
            one_cpu.rebalance()
            if interrupt is not None and interrupt.is_set():
                stop.set()  # the plant ends its loop and closes the trace; the others see the stop too
            bar.update(plant_logic.ticks_done)
    finally:
        bar.close()
