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
from emulator.runner.records import NodeRecord
from emulator.runner.segments import process_segments
from emulator.scenario import Scenario

#: start order (the plant is the clock, so it starts last); the recorder is not a bus speaker
NODE_ORDER = ("recorder", "ecu1", "ecu2", "supervisor", "injector", "plant")
READY_TIMEOUT_S = 300.0  # a node process in the test VM imports numpy and cantools over 9p: slow (180 s
# were not enough with four node processes starting at once on a loaded 2-core host)
#: nodes started together once the recorder is listening (the plant, the clock, comes after them)
PARALLEL_NODES = ("ecu1", "ecu2", "supervisor", "injector")
NON_CLOCK_WAIT_S = 15.0  # after the plant ended: how long the other nodes may take to see BenchState stopping
LATENESS_FILE = "tick_lateness_us.csv"


class ProcessNodeControl:
    """Node faults for processes (a `NodeControl`): SIGKILL, or SIGSTOP and SIGCONT after the freeze."""

    def __init__(self, pids: dict[str, int]) -> None:
        self.pids = pids
        self.killed: set[str] = set()

    def kill(self, node: str) -> None:
        pid = self.pids.get(node)
        if pid:
            _signal_quietly(pid, signal.SIGKILL)
            self.killed.add(node)

    def freeze(self, node: str, duration_s: float) -> None:
        pid = self.pids.get(node)
        if not pid or not _signal_quietly(pid, signal.SIGSTOP):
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
        _stop_after_the_plant(procs["recorder"], closing_time_s(logs, scenario.n_ticks))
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
        stdout = procs[name].stdout
        assert stdout is not None  # started with stdout=PIPE
        answers[name] = stdout.readline().strip()
        if answers[name] == "ready":
            stdout.read()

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


def _stop_after_the_plant(proc: subprocess.Popen, extra_s: float = 0.0) -> None:
    """Every node stops by itself on the plant's BenchState stopping (the recorder once the bus went quiet
    after it); one that missed it (the plant died, or a lost udp datagram) gets SIGTERM, which makes it
    close its files and write its counters (marked `stopped_by_signal`), and SIGKILL if even that fails."""
    try:
        proc.wait(timeout=NON_CLOCK_WAIT_S + extra_s)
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
