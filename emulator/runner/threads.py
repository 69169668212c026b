"""Every node a thread of this process, each on its own python-can bus instance (`virtual`, `local`)."""

from __future__ import annotations

import os
import sys
import threading
import time
from pathlib import Path

from emulator.errors import UsageError
from emulator.nodes.canlog import closing_time_s
from emulator.protocol.bench import HELLO_OF
from emulator.runner.buslayout import BusLayout
from emulator.runner.busspec import BusSpec
from emulator.runner.records import NodeRecord, host_stats
from emulator.runner.segments import segment_channel, segment_nodes
from emulator.scenario import Scenario


class ThreadNodeControl:
    """Node faults for threads (a `NodeControl`): a killed host stops at once, a frozen host sleeps."""

    def __init__(self) -> None:
        self.hosts: dict = {}
        self.killed: set[str] = set()

    def kill(self, node: str) -> None:
        host = self.hosts.get(node)
        if host is not None:
            host.kill()
            self.killed.add(node)

    def freeze(self, node: str, duration_s: float) -> None:
        host = self.hosts.get(node)
        if host is not None:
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
) -> list[NodeRecord]:
    """Every node a thread of this process. `logic_factories` (node name -> callable(scenario, proto,
    control) -> NodeLogic) replaces a node's logic with the user's own; `external` nodes are not started
    here (the user runs them on the same bus and they answer the plant's handshake themselves).
    `io_bus`: the io segment's own bus (`--io-bus`); `logs`: extra logs of every frame (`--log`)."""
    from emulator.nodes.factory import build_logic
    from emulator.nodes.gateway import Gateway
    from emulator.nodes.recorder import Recorder
    from emulator.protocol import Protocol
    from emulator.runner.clock import PlantHost
    from emulator.runner.host import NodeHost

    shared = Protocol.load()  # immutable lookups and codecs; E2E state lives in per-node senders/receivers
    proto_for = lambda: shared  # noqa: E731
    segments = segment_nodes(scenario, two_buses=io_bus is not None)
    layout = BusLayout(bus, io_bus)
    timeout = scenario.bench.lockstep_timeout_s
    control = ThreadNodeControl()
    stop = threading.Event()
    records: dict[str, NodeRecord] = {}
    buses = []

    def open_bus(spec: BusSpec | BusLayout):
        b = spec.open(shared) if isinstance(spec, BusLayout) else spec.open()
        buses.append(b)
        return b

    recorder = Recorder(open_bus(layout), out_dir / "can.log", channel_name=bus.channel, extra_logs=logs)
    gateway = None
    if segments:
        main_bus = open_bus(bus)
        segment_buses = {node: open_bus(segment_channel(bus, node)) for node in segments}
        gateway = Gateway(proto_for(), scenario, main_bus, segment_buses, stop_event=stop)
    hosts = {}
    factories = logic_factories or {}
    for name in ("injector", "ecu1", "ecu2", "supervisor"):
        if name in external:
            continue
        spec = layout.with_control(segment_channel(bus, name)) if name in segments else layout
        if name in factories:
            logic = factories[name](scenario, proto_for(), control)
        else:
            logic = build_logic(name, scenario, proto_for(), control=control)
        hosts[name] = NodeHost(
            logic,
            open_bus(spec),
            realtime=realtime,
            lockstep_timeout_s=timeout,
            stop_event=stop,
            hello_name=HELLO_OF[name],
        )
        records[name] = NodeRecord(name, os.getpid(), str(spec))
    control.hosts = hosts
    plant_spec = layout.with_control(segment_channel(bus, "plant")) if "plant" in segments else layout
    plant_logic = build_logic("plant", scenario, proto_for(), out_dir=out_dir)
    plant = PlantHost(
        plant_logic,
        open_bus(plant_spec),
        realtime=realtime,
        lockstep_timeout_s=2 * timeout,
        n_ticks=scenario.n_ticks,
        tick_s=scenario.tick_s,
        expected_hellos=[HELLO_OF[n] for n in (*hosts, *external)],
        stop_event=stop,
    )
    records["plant"] = NodeRecord("plant", os.getpid(), str(plant_spec))
    records["recorder"] = NodeRecord("recorder", os.getpid(), str(layout))

    errors: dict[str, BaseException] = {}

    def target(name, fn):
        def body():
            records[name].start_time = time.time()
            try:
                fn()
            except BaseException as exc:  # reported in nodes.json and the exit status
                errors[name] = exc
                stop.set()
            records[name].end_time = time.time()

        return body

    threads = [threading.Thread(target=target("recorder", recorder.run), name="recorder", daemon=True)]
    if gateway is not None:
        threads.append(threading.Thread(target=target("gateway", gateway.run), name="gateway", daemon=True))
        records["gateway"] = NodeRecord("gateway", os.getpid(), str(bus))
    for name, host in hosts.items():
        threads.append(threading.Thread(target=target(name, host.run), name=name, daemon=True))
    plant_thread = threading.Thread(target=target("plant", plant.run), name="plant", daemon=True)
    for th in threads:
        th.start()
    plant_thread.start()
    try:
        _wait_with_progress(plant_thread, plant_logic, scenario.n_ticks, progress)
    except KeyboardInterrupt:
        stop.set()
        plant_thread.join()
        raise
    finally:
        stop.set()
        for th in threads[1:]:
            th.join(timeout=10)
        recorder.stop()
        threads[0].join(timeout=10 + closing_time_s(logs, scenario.n_ticks))  # MF4 is written now
        for b in buses:
            b.shutdown()
    for name, exc in errors.items():
        if not isinstance(exc, UsageError) or name == "plant":
            records.setdefault(name, NodeRecord(name, os.getpid(), str(bus))).stats["error"] = repr(exc)
    first = next((e for n, e in errors.items() if n != "plant"), errors.get("plant"))
    if isinstance(first, UsageError):
        raise first
    if first is not None and "plant" in errors:
        raise RuntimeError(f"a bench thread failed: {first!r}") from first
    for name, host in list(hosts.items()) + [("plant", plant)]:
        rec = records[name]
        rec.stats = host_stats(host)
        rec.killed_on_purpose = name in control.killed
        rec.exit_status = 1 if name in errors or host.stats.handler_errors else 0
        if name in errors:
            rec.stats["error"] = repr(errors[name])
    records["recorder"].stats = recorder.stats()
    records["recorder"].exit_status = 1 if "recorder" in errors else 0
    if gateway is not None:
        records["gateway"].stats = gateway.stats()
        records["gateway"].exit_status = 1 if "gateway" in errors else 0
    return [records[n] for n in records]


def _wait_with_progress(thread: threading.Thread, plant_logic, n_ticks: int, progress: bool) -> None:
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n_ticks, unit="tick", desc="bench", leave=False, file=sys.stderr)
    done = 0
    while thread.is_alive():
        thread.join(timeout=0.2)
        if bar is not None:
            now = min(n_ticks, plant_logic.ticks_done)
            bar.update(now - done)
            done = now
    if bar is not None:
        bar.close()
