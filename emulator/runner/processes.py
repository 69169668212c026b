"""Every node its own OS process (`sbw-hil node NAME ...`), started in its own process group, killed with
the whole group at the end, on Ctrl-C, or when one dies; and the node control of processes (signals).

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
from pathlib import Path

from emulator.errors import UsageError
from emulator.nodes.canlog import closing_time_s
from emulator.protocol.bench import FAULTABLE_NODES
from emulator.runner.buslayout import BusLayout
from emulator.runner.busspec import BusSpec
from emulator.runner.forkserver import SERVERS, ForkedProcess, ForkServerError, enabled
from emulator.runner.interrupt import Interrupt, Interrupted
from emulator.runner.progress import Progress
from emulator.runner.records import NodeRecord
from emulator.runner.segments import process_segments
from emulator.scenario import Scenario

#: a node's process: forked from the fork server, or (no server, or a recorder writing MF4, which needs
#: asammdf that the server keeps out) started with Popen
NodeProcess = subprocess.Popen | ForkedProcess


#: start order (the plant is the clock, so it starts last); the recorder is not a bus speaker
NODE_ORDER = ("recorder", "ecu1", "ecu2", "supervisor", "injector", "plant")
READY_TIMEOUT_S = 300.0  # a node process in the test VM imports numpy and cantools over 9p: slow (180 s
# were not enough with four node processes starting at once on a loaded 2-core host)
#: environment variable that overrides READY_TIMEOUT_S (s), for machines slower still (TCG under a flood)
READY_TIMEOUT_ENV = "SBW_HIL_READY_TIMEOUT_S"
#: nodes started together once the recorder is listening (the plant, the clock, comes after them)
PARALLEL_NODES = ("ecu1", "ecu2", "supervisor", "injector")
NON_CLOCK_WAIT_S = 15.0  # after the plant ended: how long the other nodes may take to see BenchState stopping
LATENESS_FILE = "tick_lateness_us.csv"


class ProcessNodeControl:
    """Node faults for processes (a `NodeControl`): realtime: SIGKILL, or SIGSTOP and SIGCONT after the
    freeze, when the injector asks. Lockstep: the victim acts at its own tick from the fault schedule (it
    SIGKILLs itself before running its kill tick: `sbw-hil node`), so a signal from here, landing at
    whatever tick the victim has reached, would make the run depend on the wall clock: a kill is only
    recorded and a freeze is nothing."""

    def __init__(self, pids: dict[str, int], realtime: bool = True) -> None:
        self.pids = pids
        self.killed: set[str] = set()
        self.realtime = realtime

    def kill(self, node: str) -> None:
        pid = self.pids.get(node)
        if pid:
            if self.realtime:
                _signal_quietly(pid, signal.SIGKILL)
            self.killed.add(node)

    def freeze(self, node: str, duration_s: float) -> None:
        pid = self.pids.get(node)
        if not self.realtime or not pid or not _signal_quietly(pid, signal.SIGSTOP):
            return
        timer = threading.Timer(duration_s, lambda: _signal_quietly(pid, signal.SIGCONT))
        timer.daemon = True
        timer.start()


def _signal_quietly(pid: int, sig: int) -> bool:
    try:
        os.kill(pid, sig)
    except ProcessLookupError:
        return False
    return True


def node_environment() -> dict[str, str]:
    """The environment of every node process: this process's, stdout unbuffered (`ready`, `tick K`)."""
    return dict(os.environ, PYTHONUNBUFFERED="1")


def prestart_fork_server():
    """The fork server for this process's node environment, started now if it is not running (the command
    calls this as soon as it knows it will start processes, so the server's imports overlap its own
    set-up); None when SBW_HIL_FORKSERVER=0."""
    env = node_environment()
    return SERVERS.server_for(env) if enabled(env) else None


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
        return [f"--pid={n}={p.pid}" for n, p in procs.items() if n in FAULTABLE_NODES] + [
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
    interrupt: Interrupt | None = None,
) -> list[NodeRecord]:
    """Every node its own OS process (`sbw-hil node NAME`); nodes.json from each node's own stats file.

    Start order: the recorder (ready = its socket is bound, so it logs from the first frame), then the
    ECUs, the supervisor and the injector together (each imports numpy and cantools: in parallel that
    takes half the time on two cores), then the plant, whose handshake holds tick 0 until every node has
    answered on the bus. A victim of a frame-fault rule runs on its own segment (`process_segments`)
    and the injector process gateways it to the bus. When `interrupt` is set (a signal), every node gets
    SIGTERM (`_terminate_all`) and the records are collected as after a normal end."""
    (out_dir / "nodes").mkdir(parents=True, exist_ok=True)
    scenario_path = out_dir / "scenario.toml"
    segments = process_segments(scenario, bus, io_bus)
    layout = BusLayout(bus, io_bus)
    procs: dict[str, NodeProcess] = {}
    records: dict[str, NodeRecord] = {}
    env = node_environment()
    server = prestart_fork_server()
    no_mf4_log = not any(Path(p).suffix.lower() == ".mf4" for p in logs)

    def start(name: str) -> None:
        spec = layout.with_control(segments[name]) if name in segments else layout
        extra = _extra_arguments(name, procs, segments)
        if name == "recorder":
            extra += [f"--log={path}" for path in logs]
        cmd = node_command(name, scenario_path, spec, realtime, out_dir, extra)
        procs[name] = _launch(cmd, env, server if no_mf4_log or name != "recorder" else None)
        records[name] = NodeRecord(name, procs[name].pid, str(spec), start_time=time.time())

    try:
        start("recorder")
        _await_ready(["recorder"], procs, interrupt)
        for name in PARALLEL_NODES:
            start(name)
        _await_ready(list(PARALLEL_NODES), procs, interrupt)
        start("plant")
        ticks_done: dict[str, int] = {}
        _await_ready(["plant"], procs, interrupt, ticks_done)
        _wait_plant(procs["plant"], ticks_done, scenario, progress, interrupt)
        for name in PARALLEL_NODES:
            _stop_after_the_plant(procs[name])
        _stop_after_the_plant(procs["recorder"], closing_time_s(logs, scenario.n_ticks, scenario.io_per_tick))
    except Interrupted:
        _terminate_all(procs)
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


def _launch(cmd: list[str], env: dict[str, str], server) -> NodeProcess:
    """Start one node process: forked from `server` when given (cmd is `python -m emulator node ...`),
    else, or when the server failed, as a fresh interpreter in its own session."""
    if server is not None:
        try:
            return server.launch(cmd[3:], os.getcwd(), env)
        except ForkServerError as exc:
            sys.stderr.write(f"sbw-hil: warning: {exc}; starting the node as a fresh process\n")
    return subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=None, env=env, start_new_session=True, text=True
    )


def _terminate_all(procs: dict[str, NodeProcess]) -> None:
    """An interrupted run: SIGTERM to every node's process group (each closes its files and writes its
    counters), the plant first so the others see its stopping tick; SIGKILL for one that does not end."""
    order = sorted(procs, key=lambda n: n != "plant")
    for name in order:
        if procs[name].poll() is None:
            try:
                os.killpg(procs[name].pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
    for name in order:
        _wait_or_kill(procs[name], NON_CLOCK_WAIT_S)


def _check_interrupt(interrupt: Interrupt | None) -> None:
    if interrupt is not None and interrupt.is_set():
        raise Interrupted()


def _await_ready(
    names: list[str],
    procs: dict[str, NodeProcess],
    interrupt: Interrupt | None = None,
    ticks_done: dict[str, int] | None = None,
) -> None:
    """Wait until every named child printed `ready` (its bus is open), all at once; then drain each
    child's stdout for good so it never blocks on a full pipe. The plant's later lines `tick K` (its tick
    counter) go into `ticks_done[name]`."""
    answers: dict[str, str] = {}

    def read(name: str) -> None:
        stdout = procs[name].stdout
        assert stdout is not None  # started with stdout=PIPE
        answers[name] = stdout.readline().strip()
        if answers[name] == "ready":
            for line in stdout:
                if ticks_done is not None and line.startswith("tick "):
                    ticks_done[name] = int(line[5:])

    readers = {name: threading.Thread(target=read, args=(name,), daemon=True) for name in names}
    for reader in readers.values():
        reader.start()
    deadline = time.monotonic() + float(os.environ.get(READY_TIMEOUT_ENV, READY_TIMEOUT_S))
    for name, reader in readers.items():
        while reader.is_alive() and name not in answers and time.monotonic() < deadline:
            reader.join(0.05)
            _check_interrupt(interrupt)
        if answers.get(name) != "ready":
            raise UsageError(
                f"node {name} did not start (exit status {procs[name].poll()}, "
                f"said {answers.get(name, '')!r})"
            )


def _wait_plant(
    proc: NodeProcess,
    ticks_done: dict[str, int],
    scenario: Scenario,
    progress: bool,
    interrupt: Interrupt | None,
) -> None:
    """Wait for the plant process, showing progress from the tick counter it reports on stdout."""
    bar = Progress(scenario.n_ticks, scenario.tick_s, enabled=progress)
    try:
        while proc.poll() is None:
            try:
                proc.wait(timeout=0.2)
            except subprocess.TimeoutExpired:
                pass
            _check_interrupt(interrupt)
            if bar.due():
                bar.update(ticks_done.get("plant", 0))
    finally:
        bar.close()


def _stop_after_the_plant(proc: NodeProcess, extra_s: float = 0.0) -> None:
    """Every node stops by itself on the plant's BenchState stopping (the recorder once the bus went quiet
    after it); one that missed it (the plant died, or a lost udp datagram) gets SIGTERM, which makes it
    close its files and write its counters (marked `stopped_by_signal`), and SIGKILL if even that fails."""
    try:
        proc.wait(timeout=NON_CLOCK_WAIT_S + extra_s)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGTERM)
        _wait_or_kill(proc, NON_CLOCK_WAIT_S)


def _wait_or_kill(proc: NodeProcess, timeout_s: float) -> None:
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        _kill_group(proc)


def _kill_group(proc: NodeProcess) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()
