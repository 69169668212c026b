"""`sbw-hil node NAME`: one node in the foreground, so that a user can start the bench by hand in several
terminals, or leave one node out and plug in their own (it must answer the plant's handshake with its
`*_Hello` frame; see `--expect`). `sbw-hil node replay --log FILE --as NODE` stands in for NODE with its
recorded frames, sent at the bench ticks they carry (`emulator.nodes.replay`)."""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

from emulator.commands._common import (
    add_bus_arguments,
    bus_layout,
    load_scenario,
    log_paths,
)
from emulator.errors import UsageError
from emulator.protocol.bench import HELLO_OF, NODE_NAMES

if TYPE_CHECKING:
    from emulator.scenario import Scenario

#: how long the recorder on two buses waits for quiet after the end of the run (s): the io bus's reader
#: thread may deliver its last frames after the control bus's stopping tick (seen in the TCG VM)
TWO_BUS_DRAIN_QUIET_S = 1.0
#: what `sbw-hil node` runs: the bench's nodes and the replay of a recorded one
COMMAND_NODES = (*NODE_NAMES, "replay")


def add_arguments(parser) -> None:
    parser.add_argument("name", choices=COMMAND_NODES, metavar="NAME", help=", ".join(COMMAND_NODES))
    parser.add_argument("--scenario", required=True, metavar="SCENARIO.toml")
    add_bus_arguments(parser)
    parser.add_argument(
        "--as",
        dest="replay_as",
        metavar="NODE",
        help="replay only: the node whose frames from --log are sent (ecu1, ecu2, supervisor, injector); "
        "--log is then the recorded log to read",
    )
    parser.add_argument("--clock", choices=("lockstep", "realtime"))
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument(
        "--out",
        metavar="DIR",
        default=".",
        help="where the plant writes trace.csv and the recorder can.log (default: the current directory)",
    )
    parser.add_argument(
        "--expect",
        metavar="NODES",
        default="ecu1,ecu2,supervisor,injector",
        help="plant only: the nodes whose hello it waits for before tick 0",
    )
    parser.add_argument("--stats", metavar="FILE", help="write this node's counters as JSON at exit")
    parser.add_argument("--announce-ready", action="store_true", help="print 'ready' once the bus is open")
    parser.add_argument(
        "--cpus",
        metavar="LIST",
        help="realtime only: pin this node to these CPUs (comma-separated; default: not pinned)",
    )
    parser.add_argument(
        "--pid",
        action="append",
        default=[],
        metavar="NODE=PID",
        help="injector only: process ids for node faults",
    )
    parser.add_argument(
        "--gateway",
        action="append",
        default=[],
        metavar="NODE=SPEC",
        help="injector only: NODE runs on the segment bus SPEC; the injector forwards it to "
        "--bus through the scenario's frame-fault rules (repeatable)",
    )


def _parse_pids(items: list[str]) -> dict[str, int]:
    pids = {}
    for item in items:
        node, _, pid = item.partition("=")
        if node not in NODE_NAMES or not pid.isdigit():
            raise UsageError(f"--pid expects NODE=PID, got {item!r}")
        pids[node] = int(pid)
    return pids


def _parse_gateways(items: list[str]):
    from emulator.runner import busspec

    segments = {}
    for item in items:
        node, _, spec = item.partition("=")
        if node not in NODE_NAMES or not spec:
            raise UsageError(f"--gateway expects NODE=SPEC, got {item!r}")
        segments[node] = busspec.parse(spec)
    return segments


class _OwnEchoFilter:
    """A python-can bus that hides its own sent frames coming back, for udp_multicast (which loops every
    datagram back to the sending socket): without it a gateway would forward its own forwards forever.
    Each sent (id, payload) is swallowed once when it comes back; other frames pass unchanged."""

    def __init__(self, bus) -> None:
        self.bus = bus
        self._sent: dict[tuple[int, bytes], int] = {}
        self._lock = threading.Lock()
        self.echoes_dropped = 0

    def send(self, msg, timeout=None) -> None:
        key = (msg.arbitration_id, bytes(msg.data))
        with self._lock:
            self._sent[key] = self._sent.get(key, 0) + 1
        self.bus.send(msg, timeout)

    def recv(self, timeout=None):
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            remaining = None if deadline is None else max(0.0, deadline - time.monotonic())
            msg = self.bus.recv(remaining)
            if msg is None:
                return None
            key = (msg.arbitration_id, bytes(msg.data))
            with self._lock:
                pending = self._sent.get(key, 0)
                if pending:
                    self._sent[key] = pending - 1
                    self.echoes_dropped += 1
                    continue
            return msg

    def shutdown(self) -> None:
        self.bus.shutdown()


class _SegmentGateway:
    """The injector's gateway between the victims' segments and the main bus, in threads of its process."""

    FORWARD_END_TIMEOUT_S = 5.0

    def __init__(self, proto, scenario: Scenario, main_spec, segments: dict, n_ticks: int) -> None:
        from emulator.nodes.gateway import Gateway

        self.n_ticks = n_ticks
        specs = [main_spec, *segments.values()]
        bench_ids = [m.frame_id for m in proto.specs()]
        # unfiltered: a gateway forwards every frame between a segment and the bus
        opened = [spec.open(bench_ids=bench_ids) for spec in specs]
        self.buses = [
            bus if spec.interface != "udp_multicast" else _OwnEchoFilter(bus)
            for spec, bus in zip(specs, opened)
        ]
        self.gateway = Gateway(proto, scenario, self.buses[0], dict(zip(segments, self.buses[1:])))
        self.thread = threading.Thread(target=self.gateway.run, name="gateway", daemon=True)

    def start(self) -> None:
        self.thread.start()

    def stop(self) -> dict:
        """Stop once the plant's end of run (PLANT_Tick n_ticks, stopping) has passed to the segments, so
        the victims stop too; a pump finishes the frame in hand before its thread ends."""
        deadline = time.monotonic() + self.FORWARD_END_TIMEOUT_S
        while self.gateway.now_tick < self.n_ticks and time.monotonic() < deadline:
            self.gateway.stop_event.wait(0.01)
        self.gateway.stop()
        self.thread.join(10)
        for bus in self.buses:
            bus.shutdown()
        out = self.gateway.stats()
        out["own_echoes_dropped"] = sum(getattr(bus, "echoes_dropped", 0) for bus in self.buses)
        return out


def _process_usage() -> dict:
    """CPU time and peak memory of this process (getrusage at exit), and the CPU time of the children it
    waited for (the plant's trace writer process)."""
    import resource

    usage = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return {
        "process_cpu_user_s": usage.ru_utime,
        "process_cpu_system_s": usage.ru_stime,
        "children_cpu_s": children.ru_utime + children.ru_stime,
        "max_rss_kib": usage.ru_maxrss,
        "voluntary_switches": usage.ru_nvcsw,
        "involuntary_switches": usage.ru_nivcsw,
    }


def run(args) -> int:
    from emulator.nodes.canlog import skip_mf4_support

    skip_mf4_support(args.logs)
    from emulator.runner.buslayout import BusLayout

    scen = load_scenario(args.scenario, args.overrides, args.clock)
    spec, io_spec = bus_layout(args)
    layout = BusLayout(spec, io_spec)
    out = Path(args.out)
    if args.replay_as and args.name != "replay":
        raise UsageError("--as is for `sbw-hil node replay` only")
    if args.name not in ("recorder", "replay") and args.logs:
        raise UsageError("--log is for the recorder (extra logs) and replay (the log to replay) only")
    replay_logic = _replay_logic(args, scen.io_per_tick) if args.name == "replay" else None
    logs = log_paths(args, out) if args.name == "recorder" else []
    out.mkdir(parents=True, exist_ok=True)
    stop = threading.Event()
    signalled: list[int] = []

    def on_signal(signum, _frame) -> None:
        signalled.append(signum)
        stop.set()

    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, on_signal)
    from emulator.protocol import Protocol

    stats: dict = {"start_time": time.time()}
    proto = Protocol.load()
    bench_ids = [m.frame_id for m in proto.specs()]
    opened: list = []

    def open_bus(receive_ids=None):
        """The node's bus; `receive_ids`: the frame IDs its logic consumes (None: every frame)."""
        bus = layout.open(proto, receive_ids=receive_ids, bench_ids=bench_ids)
        opened.append(bus)
        return bus

    try:
        if args.name == "recorder":
            stats.update(
                _run_recorder(args, spec, proto, open_bus, out, stop, logs, two_buses=io_spec is not None)
            )
        elif args.name == "plant":
            stats.update(_run_plant(args, scen, proto, open_bus, out, stop))
        else:
            stats.update(_run_node(args, scen, spec, proto, open_bus, stop, replay_logic))
    finally:
        for bus in opened:
            bus.shutdown()
        stats["end_time"] = time.time()
        stats.update(_process_usage())
        stats["stopped_by_signal"] = bool(signalled)
        if args.stats:
            Path(args.stats).parent.mkdir(parents=True, exist_ok=True)
            Path(args.stats).write_text(json.dumps(stats, indent=2) + "\n", encoding="utf-8")
    return 1 if stats.get("handler_errors") else 0


def _replay_logic(args, io_per_tick: int):
    """The replay node's logic from --log and --as (read before the bus opens: a bad log is one line)."""
    from emulator.nodes.replay import REPLAYABLE, ReplayLogic
    from emulator.protocol import Protocol

    if not args.replay_as:
        raise UsageError(f"node replay needs --as NODE ({', '.join(REPLAYABLE)})")
    if len(args.logs) != 1:
        raise UsageError("node replay needs exactly one --log FILE (the recorded log)")
    return ReplayLogic(Protocol.load(), args.replay_as, args.logs[0], io_per_tick)


def _run_recorder(
    args, spec, proto, open_bus, out: Path, stop: threading.Event, logs: list[Path], two_buses: bool = False
) -> dict:
    from emulator.nodes.recorder import Recorder, bench_end_detector

    recorder = Recorder(
        open_bus(),  # no filter: the recorder logs every frame, foreign ones too
        out / "can.log",
        channel_name=spec.channel,
        stop_event=stop,
        end_of_run=bench_end_detector(proto),
        known_ids=frozenset(m.frame_id for m in proto.specs()),
        extra_logs=logs,
        drain_quiet_s=TWO_BUS_DRAIN_QUIET_S if two_buses else 0.2,
    )
    niceness = _lower_priority(RECORDER_NICE)
    _announce(args)
    recorder.run()
    return {**recorder.stats(), "nice": niceness}


def _run_plant(args, scen: Scenario, proto, open_bus, out: Path, stop: threading.Event) -> dict:
    from emulator.nodes.factory import build_logic
    from emulator.runner.clock import PlantHost
    from emulator.runner.fault_schedule import FaultSchedule
    from emulator.runner.host import plant_receive_ids
    from emulator.runner.records import host_stats, write_lateness

    expected = [n.strip() for n in args.expect.split(",") if n.strip()]
    for n in expected:
        if n not in HELLO_OF:
            raise UsageError(f"--expect: unknown node {n!r}; allowed: {', '.join(HELLO_OF)}")
    hellos = [HELLO_OF[n] for n in expected]
    logic = build_logic("plant", scen, proto, out_dir=out)
    host = PlantHost(
        logic,
        open_bus(plant_receive_ids(logic, hellos)),
        realtime=scen.clock == "realtime",
        lockstep_timeout_s=2 * scen.bench.lockstep_timeout_s,
        n_ticks=scen.n_ticks,
        tick_s=scen.tick_s,
        expected_hellos=hellos,
        stop_event=stop,
        progress_out=sys.stdout if args.announce_ready else None,
        schedule=FaultSchedule.from_scenario(proto, scen),
        slip_after_s=scen.realtime_slip_after_s,
    )
    if scen.clock == "realtime":  # its process starts now, at the ordinary priority, not mid-run
        logic.start_trace_writer()
    hygiene = _realtime_hygiene(args, scen, REALTIME_PRIORITY_PLANT)
    _announce(args)
    host.run()
    if host.stats.lateness_us:
        write_lateness(out, host.stats.lateness_us, logic.command_age_ticks)
    return {**host_stats(host), **hygiene}


def _run_node(args, scen: Scenario, spec, proto, open_bus, stop: threading.Event, replay_logic=None) -> dict:
    """An ECU, the supervisor or the injector (with its segment gateway for frame faults), or the replay
    of a recorded one (`replay_logic`)."""
    from emulator.nodes.factory import build_logic
    from emulator.runner.fault_schedule import FaultSchedule
    from emulator.runner.host import NodeHost, node_receive_ids
    from emulator.runner.processes import ProcessNodeControl
    from emulator.runner.realtime import paused_gc
    from emulator.runner.records import host_stats

    realtime = scen.clock == "realtime"
    control = ProcessNodeControl(_parse_pids(args.pid), realtime) if args.name == "injector" else None
    if args.gateway and args.name != "injector":
        raise UsageError("--gateway is for the injector only")
    gateway = (
        _SegmentGateway(proto, scen, spec, _parse_gateways(args.gateway), scen.n_ticks)
        if args.gateway
        else None
    )
    if replay_logic is not None:
        logic, hello = replay_logic, HELLO_OF[replay_logic.name]
    else:
        logic, hello = build_logic(args.name, scen, proto, control=control), HELLO_OF[args.name]
    host = NodeHost(
        logic,
        open_bus(node_receive_ids(logic)),
        realtime=realtime,
        lockstep_timeout_s=scen.bench.lockstep_timeout_s,
        stop_event=stop,
        hello_name=hello,
        schedule=FaultSchedule.from_scenario(proto, scen),
        node_name=logic.name if replay_logic is not None else args.name,
    )
    stats: dict = _realtime_hygiene(args, scen, REALTIME_PRIORITY.get(args.name, REALTIME_PRIORITY_NODE))
    if gateway is not None:
        gateway.start()
    _announce(args)
    try:
        with paused_gc():
            host.run()
        if (
            host.killed
        ):  # lockstep: its own node_kill, before running the kill tick; a real kill, as realtime's
            os.kill(os.getpid(), signal.SIGKILL)
    finally:
        if gateway is not None:
            stats["gateway"] = gateway.stop()
    stats.update(host_stats(host))
    return stats


#: the recorder, a passive logger, runs at this niceness: when frames come faster than it can log them (a
#: flood of foreign frames) it is the one that falls behind, not the nodes that run the bench
RECORDER_NICE = 10


def _lower_priority(increment: int) -> int | str:
    try:
        return os.nice(increment)
    except OSError as exc:
        return f"not changed: {exc}"


#: SCHED_FIFO priorities in realtime mode: the clock above the nodes that answer it, the current loops (the
#: ECUs) above the outer loop (the supervisor, whose command an ECU holds) and the injector. When the CPUs
#: cannot run everything in a tick (on a 2-vCPU VM a vCPU is sometimes gone for tens of ms) the nodes whose
#: lateness does the most harm fall behind last. The recorder, a logger, stays an ordinary process.
REALTIME_PRIORITY_PLANT = 50
REALTIME_PRIORITY = {"ecu1": 45, "ecu2": 45, "supervisor": 40, "injector": 35, "replay": 45}
REALTIME_PRIORITY_NODE = 40  # a node not named above


#: the nodes whose processes run the warm-up (emulator.runner.warm_up) before a realtime handshake: those
#: that compute in their tick loop (the injector and the recorder only pass frames on)
WARMED_UP_NODES = ("plant", "ecu1", "ecu2", "supervisor")


def _realtime_hygiene(args, scen: Scenario, priority: int) -> dict:
    """In realtime mode: the warm-up (for WARMED_UP_NODES, at the ordinary priority), then SCHED_FIFO,
    mlockall, timer slack, CPU affinity (`--cpus`), each where permitted; what was applied goes into
    nodes.json (`realtime`, with `warm_up_s`)."""
    if scen.clock != "realtime":
        return {}
    from emulator.runner.realtime import apply_realtime_hygiene
    from emulator.runner.warm_up import warm_up

    try:
        cpus = [int(c) for c in args.cpus.split(",")] if args.cpus else None
    except ValueError:
        raise UsageError(f"--cpus expects CPU numbers separated by commas, got {args.cpus!r}") from None
    warm_up_s = warm_up(scen) if args.name in WARMED_UP_NODES else None
    return {"realtime": {**apply_realtime_hygiene(priority, cpus), "warm_up_s": warm_up_s}}


def _announce(args) -> None:
    if args.announce_ready:
        print("ready", flush=True)
