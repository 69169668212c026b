"""The recorder: every frame seen on the bus (or both buses), logged through python-can, counted.

It listens only (sends nothing), so `can.log` is what `candump -L` on the same bus would show, line for
line: `(1700000000.123456) vcan0 123#DEADBEEF`, CAN FD `123##1<data>`, no direction flag
(`emulator.nodes.candump_writer`).
Every `--log FILE` gets the same frames in the format of its extension (`emulator.nodes.canlog`). The
logs are flushed at least every 100 ms, so `tail -f can.log` keeps up with the run.
"""

from __future__ import annotations

import copy
import threading
import time
from collections.abc import Callable
from pathlib import Path

from emulator.nodes.canlog import LogWriters
from emulator.protocol.candump import CandumpFormatError

#: the longest the recorder goes on logging after the end of the run (or stop()), s
DRAIN_LIMIT_S = 2.0


class Recorder:
    def __init__(
        self,
        bus,
        path: str | Path,
        channel_name: str,
        stop_event: threading.Event | None = None,
        poll_s: float = 0.05,
        end_of_run: Callable | None = None,
        drain_quiet_s: float = 0.2,
        extra_logs: list[Path] | tuple = (),
        known_ids: frozenset[int] | None = None,
    ) -> None:
        """`end_of_run(msg) -> bool`: a frame that ends the run (the plant's stopping tick); the recorder then
        drains what is still in flight (until the bus is quiet for `drain_quiet_s`, DRAIN_LIMIT_S at most)
        and stops by itself. Two buses read by two threads deliver the io bus's last frames after the
        control bus's stopping tick: give them longer.
        `channel_name` names the bus in the logs for a frame that carries no channel of its own.
        `known_ids`: the DBC's frame IDs; every other frame (and every extended one) is counted as
        `foreign_frames` (the nodes' bus filters never let such frames reach them: this is where they show)."""
        self.known_ids = known_ids
        self.foreign_frames = 0
        self.end_of_run = end_of_run
        self.drain_quiet_s = drain_quiet_s
        self.bus = bus
        self.path = Path(path)
        self.extra_logs = [Path(p) for p in extra_logs]
        self.channel_name = channel_name
        self.stop_event = stop_event or threading.Event()
        self.poll_s = min(poll_s, 0.05)
        self.frames = 0
        self.fd_frames = 0
        self.error_frames = 0
        self.unloggable = 0
        self.start_time = 0.0
        self.end_time = 0.0
        self.cpu_s: float | None = None  # thread CPU of run(), s
        self.kernel_drops: int | None = None  # datagrams the kernel dropped for its socket (udp_multicast)
        # refuses a bad --log at once
        self.logs = LogWriters(self.extra_logs, channel_name, candump_log=self.path)

    def stop(self) -> None:
        self.stop_event.set()

    def _write(self, msg) -> None:
        if msg.is_error_frame:
            self.error_frames += 1
        if msg.is_fd:
            self.fd_frames += 1
        self.frames += 1
        if self.known_ids is not None and (msg.is_extended_id or msg.arbitration_id not in self.known_ids):
            self.foreign_frames += 1
        if not msg.timestamp or msg.channel is None:
            msg = copy.copy(msg)  # never change a received frame in place (the local bus shares them)
            msg.timestamp = msg.timestamp or time.time()
            msg.channel = msg.channel if msg.channel is not None else self.channel_name
        try:
            self.logs.write(msg)
        except (
            CandumpFormatError
        ):  # a frame candump could not print either (e.g. 9+ bytes, classical): count it
            self.unloggable += 1

    def run(self) -> None:
        self.start_time = time.time()
        cpu0 = time.thread_time()
        try:
            while not self.stop_event.is_set():
                msg = self.bus.recv(timeout=self.poll_s)
                if msg is None:
                    self.logs.flush()
                    continue
                self._write(msg)
                if self.end_of_run is not None and self.end_of_run(msg):
                    break
            # drain what is still in flight, then stop: until the bus is quiet, or DRAIN_LIMIT_S at most
            # (a bus that never goes quiet, e.g. under a flood of foreign frames, must not keep it alive)
            drain_end = time.monotonic() + DRAIN_LIMIT_S
            while time.monotonic() < drain_end:
                msg = self.bus.recv(timeout=self.drain_quiet_s if self.end_of_run is not None else 0.05)
                if msg is None:
                    break
                self._write(msg)
        finally:
            self.logs.stop()
            self.end_time = time.time()
            self.cpu_s = time.thread_time() - cpu0
            drops = getattr(self.bus, "dropped_datagrams", None)
            self.kernel_drops = drops() if drops is not None else None

    def stats(self) -> dict:
        return {
            "frames_received": self.frames,
            "fd_frames": self.fd_frames,
            "error_frames": self.error_frames,
            "unloggable": self.unloggable,
            "foreign_frames": self.foreign_frames if self.known_ids is not None else None,
            "log": str(self.path),
            "extra_logs": [str(p) for p in self.extra_logs],
            # CPU of the receive-and-log loop (its thread, s): the recorder's part of bench_realtime's
            # tick-loop figure; None before run()
            "cpu_s": self.cpu_s,
            # frames the kernel dropped before the recorder read them (a full socket buffer: can.log lacks
            # them); None where the bus cannot say (only udp_multicast can)
            "kernel_drops": self.kernel_drops,
        }


def bench_end_detector(proto) -> Callable:
    """A predicate for `Recorder(end_of_run=...)`: the plant's PLANT_Tick with BenchState stopping."""
    from emulator.protocol.bench import BENCH_STOPPING, BenchTickDecoder

    bench_tick = BenchTickDecoder(proto)

    def is_end(msg) -> bool:
        if not bench_tick.matches(msg.arbitration_id, msg.is_extended_id):
            return False
        try:
            return bench_tick.decode(msg.data).state == BENCH_STOPPING
        except Exception:  # noqa: BLE001 - a malformed frame is not the end of the run
            return False

    return is_end
