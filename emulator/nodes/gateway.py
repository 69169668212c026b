"""The injector's gateway: forwards a victim's segment to the main bus, through the wire-fault rules.

Frames from a segment go to the main bus and to every other segment after `WireFaults.apply` (dropped,
corrupted, re-valued, repeated or delayed); frames from the main bus go to every segment unchanged.
Delayed frames are released when a `PLANT_Tick` of their release tick passes the gateway. One thread per
bus, each blocking in `recv`; the rules are shared under a lock.
"""

from __future__ import annotations

import threading
import time

from emulator.nodes.held_frames import HeldFrames
from emulator.nodes.wire_faults import WireFaults
from emulator.protocol import Protocol
from emulator.protocol.bench import BenchTickDecoder
from emulator.scenario import Scenario

#: the longest the pumps go on forwarding what is queued after the stop, s (as the recorder's drain)
DRAIN_LIMIT_S = 2.0


class Gateway:
    def __init__(
        self,
        proto: Protocol,
        scenario: Scenario,
        main_bus,
        segment_buses: dict,
        poll_s: float = 0.05,
        stop_event: threading.Event | None = None,
    ) -> None:
        self.proto = proto
        self.wire = WireFaults.from_scenario(proto, scenario)
        self.main = main_bus
        self.segments = segment_buses
        self.poll_s = poll_s
        self.stop_event = stop_event or threading.Event()
        self._lock = threading.Lock()
        self._held: HeldFrames[tuple[list[str], object]] = HeldFrames()
        self.now_tick = 0
        self._tick_decoder = BenchTickDecoder(proto)
        self.forward_errors = 0
        #: monotonic time after which the pumps stop draining (set at the first look after the stop)
        self._drain_end: float | None = None

    def _observe_tick(self, msg) -> None:
        if self._tick_decoder.matches(msg.arbitration_id, msg.is_extended_id):
            try:
                tick = self._tick_decoder.decode(msg.data).tick
            except Exception:  # a bad frame on the bus is not the gateway's business
                return
            with self._lock:
                self.now_tick = max(self.now_tick, tick)
                due = self._held.due(self.now_tick)
            for target_names, out in due:
                self._send_to(target_names, out)

    def _send_to(self, target_names, msg) -> None:
        for name in target_names:
            bus = self.main if name == "main" else self.segments[name]
            try:
                bus.send(msg)
            except Exception:  # a full or closed bus: count, go on
                self.forward_errors += 1

    def _next(self, bus):
        """The next frame on `bus`, None when there is none: waits up to poll_s while the run goes; once
        stopped, takes only what is already queued, so that the frames sent before the end (the last io
        period's, which a loaded machine may leave in the queue until after the stop) are still forwarded
        and logged: leaving at the stop lost them from can.log (a CI run of the io frame-loss lockstep
        test, the one CPU shared with the test VM)."""
        if self.stop_event.is_set():
            if self._drain_end is None:
                self._drain_end = time.monotonic() + DRAIN_LIMIT_S
            if time.monotonic() > self._drain_end:  # a bus that never goes quiet (a flood) ends it anyway
                return None
            return bus.recv(timeout=0)
        return bus.recv(timeout=self.poll_s)

    def _pump_main(self) -> None:
        while True:
            msg = self._next(self.main)
            if msg is None:
                if self.stop_event.is_set():
                    return
                continue
            self._observe_tick(msg)
            self._send_to(list(self.segments), msg)

    def _pump_segment(self, name: str) -> None:
        import can

        bus = self.segments[name]
        others = ["main"] + [n for n in self.segments if n != name]
        while True:
            msg = self._next(bus)
            if msg is None:
                if self.stop_event.is_set():
                    return
                continue
            self._observe_tick(msg)
            if msg.is_extended_id or msg.is_error_frame:
                self._send_to(others, msg)
                continue
            with self._lock:
                results = self.wire.apply(msg.arbitration_id, bytes(msg.data), self.now_tick)
            for data, release in results:
                out = can.Message(
                    arbitration_id=msg.arbitration_id,
                    data=data,
                    is_extended_id=False,
                    is_fd=msg.is_fd,
                    bitrate_switch=msg.bitrate_switch,
                )
                if release <= self.now_tick:
                    self._send_to(others, out)
                else:
                    with self._lock:
                        self._held.hold(release, (others, out))

    def run(self) -> None:
        threads = [threading.Thread(target=self._pump_main, daemon=True)]
        threads += [
            threading.Thread(target=self._pump_segment, args=(n,), daemon=True) for n in self.segments
        ]
        for th in threads:
            th.start()
        self.stop_event.wait()
        for th in threads:
            th.join(timeout=5)

    def stop(self) -> None:
        self.stop_event.set()

    def stats(self) -> dict:
        c = self.wire.counters
        return {
            "forwarded": c.forwarded,
            "dropped": c.dropped,
            "corrupted": c.corrupted,
            "wrong_value": c.wrong_value,
            "repeated": c.repeated,
            "delayed": c.delayed,
            "forward_errors": self.forward_errors,
        }
