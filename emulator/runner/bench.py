"""Start every node of a scenario on a bus, wait for the end, stop them, never leave orphans.

- `virtual`: the nodes are threads of this process, each on its own python-can virtual bus instance;
- `socketcan`, `udp_multicast`: every node is its own OS process (`sbw-hil node NAME ...`), started in
  its own process group, killed with the whole group at the end, on Ctrl-C, or when one dies.

Readiness is never a sleep: a child reports ready on its stdout once its bus is open, the recorder is
started first, the plant last, and the plant's bus handshake (`PLANT_Tick` waiting -> `*_Hello`) holds
tick 0 until every node answered.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

from emulator.errors import UsageError
from emulator.protocol.bench import DBC_NODE_OF, HELLO_OF
from emulator.runner.buslayout import BusLayout
from emulator.runner.busspec import BusSpec
from emulator.scenario import Scenario

#: start order (the plant is the clock, so it starts last); the recorder is not a bus speaker
NODE_ORDER = ("recorder", "ecu1", "ecu2", "supervisor", "injector", "plant")
READY_TIMEOUT_S = 180.0  # a node process in the test VM imports numpy and cantools over 9p: slow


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


def segment_nodes(scenario: Scenario, two_buses: bool = False) -> set[str]:
    """Nodes whose frames a frame-fault rule targets: each is started on its own segment of the control
    bus. With an io bus of its own, a rule on an io message is refused (the gateway sits on the control
    bus; on one bus both segments share it)."""
    from emulator.protocol import Protocol

    proto = None
    out: set[str] = set()
    for fault in scenario.faults:
        if fault.is_frame_fault and fault.message is not None:
            proto = proto or Protocol.load()
            if two_buses and proto.segment(fault.message) == "io":
                raise UsageError(
                    f"frame fault on {fault.message}: with --io-bus, frame faults act on the control bus "
                    "only; run io frame faults on one bus"
                )
            sender = proto.sender_of(fault.message)
            out.update(n for n, dbc in DBC_NODE_OF.items() if dbc == sender)
    return out


def segment_channel(main: BusSpec, node: str) -> BusSpec:
    return main.with_channel(f"{main.channel}-{node}")


# ---------------------------------------------------------------------------------------- threads
class _ThreadControl:
    """Node faults for threads: a killed host stops at once, a frozen host sleeps."""

    def __init__(self) -> None:
        self.hosts: dict = {}
        self.killed: set[str] = set()

    def kill(self, node: str) -> None:
        host = self.hosts.get(node)
        if host is not None:
            host.killed = True
            self.killed.add(node)

    def freeze(self, node: str, duration_s: float) -> None:
        host = self.hosts.get(node)
        if host is not None:
            host.frozen_until = time.monotonic() + duration_s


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
    control = _ThreadControl()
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
        threads[0].join(timeout=10)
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


def host_stats(host) -> dict:
    s = host.stats
    out = {
        "frames_sent": s.frames_sent,
        "send_errors": s.send_errors,
        "handler_errors": s.handler_errors,
        "first_error": s.first_error,
        "ticks_run": s.ticks_run,
        "cpu_s": s.cpu_s,
        "wall_s": s.end_wall - s.start_wall,
    }
    out.update(host.logic.stats())
    if hasattr(s, "lateness_summary"):
        out["ticks"] = s.ticks
        out["loop_wall_s"] = s.loop_wall_s
        out["deadline_misses"] = s.deadline_misses
        out["tick_lateness_us"] = s.lateness_summary()
    return out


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


# ---------------------------------------------------------------------------------------- processes
#: nodes started together once the recorder is listening (the plant, the clock, comes after them)
PARALLEL_NODES = ("ecu1", "ecu2", "supervisor", "injector")
NODE_FAULT_TARGETS = ("ecu1", "ecu2", "supervisor")
NON_CLOCK_WAIT_S = 15.0  # after the plant ended: how long the other nodes may take to see BenchState stopping
LATENESS_FILE = "tick_lateness_us.csv"


def process_segments(scenario: Scenario, bus: BusSpec, io_bus: BusSpec | None = None) -> dict[str, BusSpec]:
    """The own segment of each node a frame-fault rule targets, on a process bus.

    socketcan: the next free vcan devices after the main one, in node-name order (vcan0 -> vcan1, vcan2,
    ...; with `--io-bus socketcan:vcan1` the io bus takes vcan1, so the first segment is vcan2); they must
    exist (one clear line saying how to create them otherwise). udp_multicast: the next free IPv4 groups
    (239.74.163.2 -> 239.74.163.3, ...). The injector's own gateway forwards each segment to the bus."""
    victims = sorted(segment_nodes(scenario, two_buses=io_bus is not None))
    if not victims:
        return {}
    from emulator.runner import busspec

    taken = {bus.channel} | ({io_bus.channel} if io_bus is not None else set())
    if bus.interface == "socketcan":
        stem = bus.channel.rstrip("0123456789")
        digits = bus.channel[len(stem) :]
        if not digits:
            raise UsageError(
                f"frame faults on --bus {bus}: the victim's segment is the next vcan device, "
                f"so the main one must end in a number (e.g. vcan0)"
            )
        channels = (f"{stem}{n}" for n in range(int(digits) + 1, int(digits) + 1000))
        out = {}
        for node in victims:
            channel = next(c for c in channels if c not in taken)
            try:
                segment = busspec.parse(f"socketcan:{channel}")
            except UsageError as exc:
                raise UsageError(f"frame faults put {node} on its own segment {channel}: {exc}") from None
            out[node] = replace(segment, fd=bus.fd, bitrate=bus.bitrate, data_bitrate=bus.data_bitrate)
        return out
    if bus.interface == "udp_multicast":
        import ipaddress

        try:
            group = ipaddress.IPv4Address(bus.channel)
        except ValueError:
            raise UsageError(f"frame faults on --bus {bus}: give an IPv4 multicast group") from None
        groups = (str(group + n) for n in range(1, 1000))
        return {node: bus.with_channel(next(g for g in groups if g not in taken)) for node in victims}
    raise UsageError(f"frame faults need the injector's gateway between segments; not on {bus.interface}")


def node_command(
    name: str,
    scenario_path: Path,
    spec: BusSpec | BusLayout,
    realtime: bool,
    out_dir: Path,
    extra: list[str] | None = None,
) -> list[str]:
    layout = spec if isinstance(spec, BusLayout) else BusLayout(spec)
    cmd = [
        sys.executable,
        "-m",
        "emulator",
        "node",
        name,
        "--scenario",
        str(scenario_path),
        "--bus",
        str(layout.control),
        "--clock",
        "realtime" if realtime else "lockstep",
        "--out",
        str(out_dir),
        "--stats",
        str(out_dir / "nodes" / f"{name}.json"),
        "--announce-ready",
    ]
    if layout.io is not None:
        cmd += ["--io-bus", str(layout.io)]
    return cmd + (extra or [])


def _extra_arguments(name: str, procs: dict, segments: dict[str, BusSpec]) -> list[str]:
    if name == "injector":
        return [f"--pid={n}={p.pid}" for n, p in procs.items() if n in NODE_FAULT_TARGETS] + [
            f"--gateway={n}={spec}" for n, spec in segments.items()
        ]
    if name == "plant":
        return [f"--expect={','.join(PARALLEL_NODES)}"]
    return []


def run_processes(
    scenario: Scenario,
    bus: BusSpec,
    realtime: bool,
    out_dir: Path,
    progress: bool = False,
    *,
    io_bus: BusSpec | None = None,
    logs: tuple[Path, ...] = (),
) -> list[NodeRecord]:
    """Every node its own OS process (`sbw-hil node NAME`); nodes.json from each node's own stats file.

    Start order: the recorder (ready = its socket is bound, so it logs from the first frame), then the
    ECUs, the supervisor and the injector together (each imports numpy and cantools: in parallel that
    takes half the time on two cores), then the plant, whose handshake holds tick 0 until every node has
    answered on the bus. A victim of a frame-fault rule runs on its own segment (`process_segments`)
    and the injector process gateways it to the bus."""
    (out_dir / "nodes").mkdir(parents=True, exist_ok=True)
    scenario_path = out_dir / "scenario.toml"
    segments = process_segments(scenario, bus, io_bus)
    layout = BusLayout(bus, io_bus)
    procs: dict[str, subprocess.Popen] = {}
    records: dict[str, NodeRecord] = {}
    env = dict(os.environ, PYTHONUNBUFFERED="1")

    def start(name: str) -> None:
        spec = layout.with_control(segments[name]) if name in segments else layout
        extra = _extra_arguments(name, procs, segments)
        if name == "recorder":
            extra += [f"--log={path}" for path in logs]
        cmd = node_command(name, scenario_path, spec, realtime, out_dir, extra)
        procs[name] = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=None, env=env, start_new_session=True, text=True
        )
        records[name] = NodeRecord(name, procs[name].pid, str(spec), start_time=time.time())

    try:
        start("recorder")
        _await_ready(["recorder"], procs)
        for name in PARALLEL_NODES:
            start(name)
        _await_ready(list(PARALLEL_NODES), procs)
        start("plant")
        _await_ready(["plant"], procs)
        _wait_plant(procs["plant"], out_dir / "trace.csv", scenario.n_ticks, progress)
        for name in PARALLEL_NODES:
            _stop_after_the_plant(procs[name])
        _stop_after_the_plant(procs["recorder"])
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                _kill_group(proc)
    for name, proc in procs.items():
        rec = records[name]
        rec.end_time = time.time()
        rec.exit_status = proc.returncode
        stats_file = out_dir / "nodes" / f"{name}.json"
        if stats_file.exists():
            data = json.loads(stats_file.read_text(encoding="utf-8"))
            rec.killed_on_purpose = bool(data.pop("killed_on_purpose", False))
            rec.start_time = data.pop("start_time", rec.start_time)
            rec.end_time = data.pop("end_time", rec.end_time)
            rec.stats = data
    for executed in records["injector"].stats.get("node_faults_executed", []):
        if executed["kind"] == "node_kill" and executed["node"] in records:
            records[executed["node"]].killed_on_purpose = True
    return [records[n] for n in NODE_ORDER]


def _await_ready(names: list[str], procs: dict[str, subprocess.Popen]) -> None:
    """Wait until every named child printed `ready` (its bus is open), all at once; then drain each
    child's stdout for good so it never blocks on a full pipe."""
    answers: dict[str, str] = {}

    def read(name: str) -> None:
        answers[name] = procs[name].stdout.readline().strip()
        if answers[name] == "ready":
            procs[name].stdout.read()

    readers = {name: threading.Thread(target=read, args=(name,), daemon=True) for name in names}
    for reader in readers.values():
        reader.start()
    deadline = time.monotonic() + READY_TIMEOUT_S
    for name, reader in readers.items():
        while reader.is_alive() and name not in answers and time.monotonic() < deadline:
            reader.join(0.05)
        if answers.get(name) != "ready":
            raise UsageError(
                f"node {name} did not start (exit status {procs[name].poll()}, "
                f"said {answers.get(name, '')!r})"
            )


def _wait_plant(proc: subprocess.Popen, trace_path: Path, n_ticks: int, progress: bool) -> None:
    """Wait for the plant process; with `progress`, a bar from the trace rows it has written."""
    if not progress:
        proc.wait()
        return
    from tqdm import tqdm

    with tqdm(total=n_ticks, unit="tick", desc="bench", leave=False, file=sys.stderr) as bar:
        while proc.poll() is None:
            time.sleep(0.2)
            rows = _count_lines(trace_path) - 1
            if rows > bar.n:
                bar.update(min(rows, n_ticks) - bar.n)


def _count_lines(path: Path) -> int:
    try:
        with open(path, "rb") as fh:
            return sum(chunk.count(b"\n") for chunk in iter(lambda: fh.read(1 << 16), b""))
    except OSError:
        return 0


def _stop_after_the_plant(proc: subprocess.Popen) -> None:
    """Every node stops by itself on the plant's BenchState stopping (the recorder once the bus went quiet
    after it); one that missed it (the plant died, or a lost udp datagram) gets SIGTERM, which makes it
    close its files and write its counters (marked `stopped_by_signal`), and SIGKILL if even that fails."""
    try:
        proc.wait(timeout=NON_CLOCK_WAIT_S)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGTERM)
        _wait_or_kill(proc, NON_CLOCK_WAIT_S)


def _wait_or_kill(proc: subprocess.Popen, timeout_s: float) -> None:
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        _kill_group(proc)


def _kill_group(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()


def write_lateness(
    out_dir: Path, lateness_us: list[float], command_age_ticks: list[int] | None = None
) -> Path:
    """The plant's per-tick lateness (us) and command age (ticks) as CSV, one row per tick, for histograms."""
    path = Path(out_dir) / LATENESS_FILE
    ages = command_age_ticks or []
    with open(path, "w", encoding="ascii") as fh:
        fh.write("tick,lateness_us,command_age_ticks\n")
        for k, late in enumerate(lateness_us):
            age = ages[k] if k < len(ages) else ""
            fh.write(f"{k},{late:.3f},{age}\n")
    return path
