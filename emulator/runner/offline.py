"""The offline runner: the same node logics, the same tick order, the same DBC encode/decode, no bus.

Frames travel between the logics in memory, through the same wire-fault rules the injector's gateway
applies on a bus, and are written to `can.log` (python-can's candump writer) with the bench time as
timestamp. Before tick 0 every node sends its handshake hello (as on a bus); then each tick:

    plant.publish(k) -> [PLANT_Tick(k)] + sensor/vehicle/steering frames   (every node receives them)
    every node's heartbeat of tick k (`NodeLogic.heartbeat`: each 100 ms of bench time)
    injector.on_bench_tick(k); plant.advance(k)
    ecu1.step(k), ecu2.step(k), supervisor.step(k) -> their frames          (every node receives them)

which is exactly the order the tagged inputs of lockstep enforce on a bus, so the trace equals the
lockstep trace. On the two-rate bench (N = io periods per tick > 1, docs/design.md) each tick runs:

    plant.publish(k) -> PLANT_Tick(k), the sense frames of io period kN, vehicle/steering frames
    injector.on_bench_tick(k)
    for j = kN .. kN+N-1:
        plant.io_sample(j) (j > kN) -> sense frames of j; plant.io_advance(j)
        ecu1.io_step(j), ecu2.io_step(j) -> duty frames of j (at j = kN also their status of tick k)
        (at j = kN) supervisor.step(k)

can.log stamps an io frame with t_j = j / current_loop_hz.
"""

from __future__ import annotations

from pathlib import Path

from emulator.nodes.base import NodeLogic, Outgoing
from emulator.nodes.held_frames import HeldFrames
from emulator.nodes.wire_faults import WireFaults
from emulator.protocol.bench import BENCH_RUNNING, BENCH_STOPPING, bench_tick_signals
from emulator.protocol.candump import format_line
from emulator.runner.fault_schedule import freeze_ticks
from emulator.runner.interrupt import Interrupt
from emulator.runner.progress import Progress
from emulator.scenario import Scenario

LOG_EPOCH_S = 1.7e9  # can.log timestamps of an offline run: this epoch + bench time


class OfflineNodeControl:
    """Node faults offline (a `NodeControl`): a killed node is no longer called, a frozen one is skipped
    until the tick its freeze ends."""

    def __init__(self, tick_s: float) -> None:
        self.killed: set[str] = set()
        self.frozen_until_tick: dict[str, int] = {}
        self.tick = 0
        self.tick_s = tick_s

    def kill(self, node: str) -> None:
        self.killed.add(node)

    def freeze(self, node: str, duration_s: float) -> None:
        until = self.tick + freeze_ticks(duration_s, self.tick_s)
        # overlapping freezes: frozen until the later end (the lockstep schedule merges them the same way)
        self.frozen_until_tick[node] = max(self.frozen_until_tick.get(node, 0), until)


class OfflineBench:
    def __init__(self, scenario: Scenario, out_dir: Path | None, channel: str = "offline") -> None:
        from emulator.nodes.factory import build_logic
        from emulator.protocol import Protocol

        self.scenario = scenario
        self.io_per_tick = scenario.io_per_tick
        self.channel = channel
        self.control = OfflineNodeControl(scenario.tick_s)
        self.proto = Protocol.load()  # shared: immutable; E2E state lives in each node's senders/receivers
        self.plant = build_logic("plant", scenario, self.proto, out_dir=out_dir)
        self.nodes = {
            name: build_logic(name, scenario, self.proto, control=self.control)
            for name in ("ecu1", "ecu2", "supervisor")
        }
        self.injector = build_logic("injector", scenario, self.proto, control=self.control)
        self.wire = WireFaults.from_scenario(self.proto, scenario)
        self._log = open(out_dir / "can.log", "w", encoding="ascii") if out_dir is not None else None
        self._held: HeldFrames[tuple[int, bytes, bool]] = HeldFrames()
        self.frames = 0
        self._victims = self._victim_ids()
        self._io_specs = [spec for spec in self.proto.specs() if spec.segment == "io"]
        self._consumers: dict[int, list[tuple[str, NodeLogic]]] = {}
        self._log_stamp_s = -1.0
        self._log_prefix = ""
        self._log_heads: dict[tuple[int, bool], str] = {}
        #: can.log lines not yet written: appended per frame, written once per CAN tick (`_flush_log`), a
        #: fifth of the cost of a text file's write per line; the same bytes in the same order
        self._log_lines: list[str] = []

    def _victim_ids(self) -> set[int]:
        return {rule.frame_id for rule in self.wire.rules}

    def _live_nodes(self):
        return [logic for name, logic in self.nodes.items() if name not in self.control.killed]

    def _consumers_of(self, frame_id: int) -> list[tuple[str, NodeLogic]]:
        """The logics that consume a frame ID (a bus's receive filter does the same on a bus), cached."""
        consumers = self._consumers.get(frame_id)
        if consumers is None:
            logics = [("plant", self.plant), *self.nodes.items()]
            consumers = self._consumers[frame_id] = [
                (name, logic) for name, logic in logics if frame_id in logic.consumed_frame_ids()
            ]
        return consumers

    def _deliver(self, frame_id: int, data: bytes, is_fd: bool, k: int, stamp_s: float | None = None) -> None:
        if frame_id not in self._victims:  # the common case (4 frames per io period): no list, no loop
            self._put(frame_id, data, is_fd, k, stamp_s)
            return
        for payload, release in self.wire.apply(frame_id, data, k):
            if release > k:
                self._held.hold(release, (frame_id, payload, is_fd))
            else:
                self._put(frame_id, payload, is_fd, k, stamp_s)

    def _put(self, frame_id: int, data: bytes, is_fd: bool, k: int, stamp_s: float | None = None) -> None:
        self.frames += 1
        if self._log is not None:
            stamp = k * self.scenario.tick_s if stamp_s is None else stamp_s
            self._log_lines.append(self._log_line(frame_id, data, is_fd, stamp))
        consumers = self._consumers.get(frame_id)
        if consumers is None:
            consumers = self._consumers_of(frame_id)
        killed = self.control.killed
        for name, logic in consumers:
            if not killed or name not in killed:
                logic.receive(frame_id, data, k)

    def _log_line(self, frame_id: int, data: bytes, is_fd: bool, stamp_s: float) -> str:
        """`format_line(...) + "\\n"` for this run's frames (bench-time stamp `stamp_s`, classical or FD with
        BRS), from a per-stamp prefix and a per-ID head instead of formatting both for every frame (a
        tenth of the cost; the same text, tested)."""
        if stamp_s != self._log_stamp_s:
            self._log_stamp_s = stamp_s
            self._log_prefix = self._stamp_prefix(stamp_s)
        head = self._log_heads.get((frame_id, is_fd))
        if head is None or (not is_fd and len(data) > 8):
            head = self._log_head(frame_id, data, is_fd)
        return f"{self._log_prefix}{head}{data.hex().upper()}\n"

    def _stamp_prefix(self, stamp_s: float) -> str:
        """The "(time) channel " start of a can.log line stamped `stamp_s` (bench time)."""
        return f"({LOG_EPOCH_S + stamp_s:.6f}) {self.channel} "

    def _log_head(self, frame_id: int, data: bytes, is_fd: bool) -> str:
        """The "ID#" (classical) or "ID##1" (FD with BRS) part of a can.log line, cached per (ID, FD); raises
        as `format_line` does for a frame it cannot write."""
        line = format_line(0.0, "", frame_id, data, is_fd=is_fd, bitrate_switch=is_fd)  # checks too
        head = self._log_heads[(frame_id, is_fd)] = line[line.index(" ", 11) + 1 :].split("#")[0] + (
            "##1" if is_fd else "#"
        )
        return head

    def _flush_log(self) -> None:
        if self._log is not None and self._log_lines:
            self._log.write("".join(self._log_lines))
            self._log_lines.clear()

    def _send(self, frames: list[Outgoing], k: int, stamp_s: float | None = None) -> None:
        victims = self._victims
        for _, frame_id, data, is_fd in frames:
            if frame_id in victims:
                self._deliver(frame_id, data, is_fd, k, stamp_s)
            else:  # the common case (4 frames per io period): `_deliver`'s first branch without the call
                self._put(frame_id, data, is_fd, k, stamp_s)

    def _release_held(self, k: int) -> None:
        for frame_id, payload, is_fd in self._held.due(k):
            self._put(frame_id, payload, is_fd, k)

    def _runs(self, name: str, logic, k: int) -> bool:
        """Whether node `name` runs tick k (not killed, not frozen); a lockstep host's timed-out wait for
        its missing inputs is noted first, as on a bus."""
        if name in self.control.killed or self.control.frozen_until_tick.get(name, -1) > k:
            return False
        missing = logic.missing_inputs(k)
        if missing:
            logic.note_timeout(missing)
        return True

    def _io_routes(self) -> dict[int, tuple[tuple, str | None]]:
        """This tick's route of every io frame (`io` segment) whose ID no wire fault names: the `receive` of
        each live consumer, and its can.log head (None: no can.log). An io frame's producer and consumers
        are fixed, so the io period routes it by one lookup instead of `_send`'s general path (which the
        victims of wire faults and every CAN-cycle frame still take); the same calls in the same order."""
        killed = self.control.killed
        routes: dict[int, tuple[tuple, str | None]] = {}
        for spec in self._io_specs:
            if spec.frame_id in self._victims:
                continue
            receivers = tuple(
                logic.receive_function(spec.frame_id)
                for name, logic in self._consumers_of(spec.frame_id)
                if name not in killed
            )
            head = None
            if self._log is not None:
                head = self._log_heads.get((spec.frame_id, spec.is_fd))
                if head is None:
                    head = self._log_head(spec.frame_id, bytes(spec.length), spec.is_fd)
            routes[spec.frame_id] = (receivers, head)
        return routes

    def _route_io(
        self, frames: list[Outgoing], k: int, stamp_s: float, prefix: str, routes: dict[int, tuple]
    ) -> None:
        """`_send(frames, k, stamp_s)` for the frames of an io period, io frames by their route (`_io_routes`;
        `prefix`: `_stamp_prefix(stamp_s)`), any other frame the general way, in the frames' order."""
        lines = self._log_lines
        for frame in frames:
            route = routes.get(frame[1])
            if route is None:
                self._send([frame], k, stamp_s)
                continue
            self.frames += 1
            receivers, head = route
            frame_id, data = frame[1], frame[2]
            if head is not None:
                lines.append(f"{prefix}{head}{data.hex().upper()}\n")
            for receive in receivers:
                receive(frame_id, data, k)

    def _run_io_periods(self, k: int) -> None:
        """The N io periods of tick k on the two-rate bench (the order of the module docstring)."""
        n_io = self.io_per_tick
        io_s = self.scenario.io_s
        ecus = [(name, self.nodes[name]) for name in ("ecu1", "ecu2")]
        running = [logic for name, logic in ecus if self._runs(name, logic, k)]
        routes = self._io_routes()
        route = self._route_io
        plant = self.plant
        first = k * n_io
        for j in range(first, first + n_io):
            stamp_s = j * io_s
            prefix = self._stamp_prefix(stamp_s)
            if j > first:
                route(plant.io_sample(j), k, stamp_s, prefix, routes)
            plant.io_advance(j)
            if plant.end_reason is not None:
                return
            for logic in running:
                route(logic.io_step(j), k, stamp_s, prefix, routes)
            if j == first and self._runs("supervisor", self.nodes["supervisor"], k):
                self._send(self.nodes["supervisor"].step(k), k)

    def run(self, progress: bool = False, interrupt: Interrupt | None = None) -> dict:
        """Every tick, or until `interrupt` is set or the plant ends the run (`plant.end_reason`); the
        trace and can.log are closed in every case."""
        from emulator.runner.realtime import paused_gc

        try:
            with paused_gc(collect=False):  # a short run is mostly start-up: no collection first
                return self._run(progress, interrupt)
        finally:
            self.plant.close()
            if self._log is not None:
                self._flush_log()
                self._log.close()

    def _run(self, progress: bool, interrupt: Interrupt | None) -> dict:
        n = self.scenario.n_ticks
        self._send(self.injector.on_handshake(), 0)
        for logic in (self.injector, *self.nodes.values()):  # the answers to the plant's handshake
            self._send([logic.hello()], 0)
        bar = Progress(n, self.scenario.tick_s, enabled=progress, label="offline")
        for k in range(n + 1):
            if (interrupt is not None and interrupt.is_set()) or self.plant.end_reason is not None:
                break
            self.control.tick = k
            frames = self.plant.publish(k)
            state = BENCH_RUNNING if k < n else BENCH_STOPPING
            self._send([self.plant.encode("PLANT_Tick", bench_tick_signals(k, state))] + frames, k)
            # delayed frames are released after PLANT_Tick(k), as the gateway releases them when it sees
            # that frame: the nodes use them in tick k, the plant (tick k already published) in tick k + 1
            self._release_held(k)
            if k >= n:
                break
            for logic in (self.plant, self.injector, *self._live_nodes()):
                self._send(logic.heartbeat(k), k)
            self.injector.on_bench_tick(k)
            if self.io_per_tick > 1:
                self._run_io_periods(k)
                if self.plant.end_reason is not None:
                    break
            else:
                self.plant.advance(k)
                if self.plant.end_reason is not None:
                    break
                for name, logic in self.nodes.items():
                    if self._runs(name, logic, k):
                        self._send(logic.step(k), k)
            self._flush_log()
            if k % 100 == 0:
                bar.update(k)
        bar.close()
        return {"frames": self.frames}
