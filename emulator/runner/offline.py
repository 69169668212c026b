"""The offline runner: the same node logics, the same tick order, the same DBC encode/decode, no bus.

Frames travel between the logics in memory, through the same wire-fault rules the injector's gateway
applies on a bus, and are written to `can.log` (python-can's candump writer) with the bench time as
timestamp. Before tick 0 every node sends its handshake hello (as on a bus); then each tick:

    plant.publish(k) -> [PLANT_Tick(k)] + sensor/vehicle/steering frames   (every node receives them)
    every node's heartbeat of tick k (`NodeLogic.heartbeat`: each 100 ms of bench time)
    injector.on_bench_tick(k); plant.advance(k)
    ecu1.step(k), ecu2.step(k), supervisor.step(k) -> their frames          (every node receives them)

which is exactly the order the tagged inputs of lockstep enforce on a bus, so the trace equals the
lockstep trace.
"""

from __future__ import annotations

from pathlib import Path

from emulator.nodes.base import Outgoing
from emulator.nodes.canlog import LogWriters
from emulator.nodes.held_frames import HeldFrames
from emulator.nodes.wire_faults import WireFaults
from emulator.protocol.bench import BENCH_RUNNING, BENCH_STOPPING, bench_tick_signals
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
        self.frozen_until_tick[node] = self.tick + max(1, int(round(duration_s / self.tick_s)))


class OfflineBench:
    def __init__(self, scenario: Scenario, out_dir: Path | None, channel: str = "offline") -> None:
        from emulator.nodes.factory import build_logic
        from emulator.protocol import Protocol

        self.scenario = scenario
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
        self._log = LogWriters([out_dir / "can.log"], channel) if out_dir is not None else None
        self._held: HeldFrames[tuple[int, bytes, bool]] = HeldFrames()
        self.frames = 0
        self._victims = self._victim_ids()

    def _victim_ids(self) -> set[int]:
        return {rule.frame_id for rule in self.wire.rules}

    def _live_nodes(self):
        return [logic for name, logic in self.nodes.items() if name not in self.control.killed]

    def _receivers(self):
        yield self.plant
        for name, logic in self.nodes.items():
            if name not in self.control.killed:
                yield logic

    def _deliver(self, frame_id: int, data: bytes, is_fd: bool, k: int) -> None:
        if frame_id in self._victims:
            results = self.wire.apply(frame_id, data, k)
        else:
            results = [(data, k)]
        for payload, release in results:
            if release > k:
                self._held.hold(release, (frame_id, payload, is_fd))
            else:
                self._put(frame_id, payload, is_fd, k)

    def _put(self, frame_id: int, data: bytes, is_fd: bool, k: int) -> None:
        self.frames += 1
        if self._log is not None:
            import can

            self._log.write(
                can.Message(
                    timestamp=LOG_EPOCH_S + k * self.scenario.tick_s,
                    channel=self.channel,
                    arbitration_id=frame_id,
                    is_extended_id=False,
                    data=data,
                    is_fd=is_fd,
                    bitrate_switch=is_fd,
                    is_rx=True,
                )
            )
        for logic in self._receivers():
            logic.receive(frame_id, data, k)

    def _send(self, frames: list[Outgoing], k: int) -> None:
        for out in frames:
            self._deliver(out.frame_id, out.data, out.is_fd, k)

    def _release_held(self, k: int) -> None:
        for frame_id, payload, is_fd in self._held.due(k):
            self._put(frame_id, payload, is_fd, k)

    def run(self, progress: bool = False) -> dict:
        n = self.scenario.n_ticks
        self._send(self.injector.on_handshake(), 0)
        for logic in (self.injector, *self.nodes.values()):  # the answers to the plant's handshake
            self._send([logic.hello()], 0)
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=n, unit="tick", desc="offline", leave=False)
        for k in range(n + 1):
            self.control.tick = k
            self._release_held(k)
            frames = self.plant.publish(k)
            state = BENCH_RUNNING if k < n else BENCH_STOPPING
            self._send([self.plant.encode("PLANT_Tick", bench_tick_signals(k, state))] + frames, k)
            if k >= n:
                break
            for logic in (self.plant, self.injector, *self._live_nodes()):
                self._send(logic.heartbeat(k), k)
            self.injector.on_bench_tick(k)
            self.plant.advance(k)
            for name, logic in self.nodes.items():
                if name in self.control.killed:
                    continue
                if self.control.frozen_until_tick.get(name, -1) > k:
                    continue
                missing = logic.missing_inputs(k)
                if missing:
                    logic.note_timeout(missing)
                self._send(logic.step(k), k)
            if bar is not None and k % 100 == 0:
                bar.update(100)
        if bar is not None:
            bar.close()
        if self._log is not None:
            self._log.stop()
        return {"frames": self.frames}
