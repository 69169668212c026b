"""The replay node: a recorded node's frames sent again at the bench ticks they carry, in place of it.

`sbw-hil node replay --log FILE --as NODE --scenario S --bus SPEC` reads FILE (any format python-can's
`can.LogReader` reads: the run's can.log, a BLF, an ASC ...), keeps the frames NODE sent (the DBC names
their sender), and gives each one its bench tick:

- a message with a Tick signal: the tick it carries (16-bit ticks unwrapped against the bench clock);
- any other frame (heartbeats, event frames): the tick of the last running `PLANT_Tick` before it in
  the log; frames before the first one (e.g. the injector arming its gate faults) are sent in the
  handshake, before tick 0.

It answers the plant's handshake like NODE and sends tick k's frames as soon as `PLANT_Tick(k)` arrives,
in lockstep and in realtime. On the two-rate bench (the scenario's `io_per_tick` N > 1) a replayed ECU
is stepped per io period as the ECU is: its io frames (`ECUx_Duty`, tagged with the io period j) go out
when the sense frame tagged j arrives, and at j = k N first its frames of tick k (status, heartbeat). So a recorded supervisor (or ECU) can be replayed against a new build of the
other nodes, tick for tick, which `canplayer` (wall time) cannot.

E2E: the frames are sent **as recorded**, alive counter and CRC included, not re-protected. The recorded
counters are already the sequence the receivers accepted, so the replay is byte for byte what was on the
bus (replaying the supervisor of a run reproduces that run's trace.csv exactly), and an E2E error that
was recorded (a corrupted frame) is replayed as such instead of being healed. Node faults (kill, freeze)
are process actions, not frames: a replayed injector replays its frames only.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from emulator.errors import UsageError
from emulator.nodes.base import NodeLogic, Outgoing
from emulator.nodes.canlog import read_log
from emulator.protocol import Protocol, ProtocolError, p01_crc_ok
from emulator.protocol.bench import BENCH_RUNNING, DBC_NODE_OF, HELLO_OF, IO_RATE_MESSAGES, BenchTickDecoder

#: nodes a replay can stand in for (the plant is the clock; the recorder sends nothing)
REPLAYABLE = tuple(HELLO_OF)


def recorded_frames(
    proto: Protocol, log: str | Path, node: str, io_per_tick: int = 1
) -> tuple[list[Outgoing], dict[int, list[Outgoing]], dict[int, list[Outgoing]]]:
    """(frames before tick 0, {tick: frames}, {io period: io frames}) that `node` sent in `log`, in log
    order; with ``io_per_tick`` 1 every frame is keyed by its tick (the single-rate bench)."""
    if node not in REPLAYABLE:
        raise UsageError(f"--as {node}: a replay stands in for one of {', '.join(REPLAYABLE)}")
    sender = DBC_NODE_OF[node]
    bench_tick = BenchTickDecoder(proto)
    hello = HELLO_OF[node]
    before: list[Outgoing] = []
    by_tick: dict[int, list[Outgoing]] = defaultdict(list)
    by_io: dict[int, list[Outgoing]] = defaultdict(list)
    now: int | None = None
    count = 0
    for frame in read_log(log):
        if frame.is_extended or frame.is_error or frame.is_remote or not proto.knows(frame.frame_id):
            continue
        if bench_tick.matches(frame.frame_id):
            try:
                decoded = bench_tick.decode(frame.data)
            except ProtocolError:
                continue
            if decoded.state == BENCH_RUNNING:
                now = decoded.tick
            continue
        name = proto.name_of(frame.frame_id)
        if proto.sender_of(name) != sender:
            continue
        out = Outgoing(name, frame.frame_id, frame.data, proto.is_fd(name))
        tick = now
        per_tag = io_per_tick if io_per_tick > 1 and name in IO_RATE_MESSAGES else 1
        try:
            tagged = proto.peek_tick(name, frame.data, reference_tick=(now or 0) * per_tag)
        except ProtocolError:
            tagged = None
        data_id = proto.data_id(name)
        if tagged is not None and (data_id is None or p01_crc_ok(frame.data, data_id)):
            if per_tag > 1:  # an io frame: sent in its io period
                by_io[tagged].append(out)
                count += 1
                continue
            tick = tagged
        if tick is None:
            if name != hello:  # the host answers the handshake with a hello of its own
                before.append(out)
        else:
            by_tick[tick].append(out)
        count += 1
    if count == 0:
        raise UsageError(f"--log {log}: no frame sent by {node} ({sender}) in it")
    return before, dict(by_tick), dict(by_io)


class ReplayLogic(NodeLogic):
    """Stands in for `node`: sends its recorded frames of tick k when PLANT_Tick(k) arrives."""

    inputs: dict[str, int | None] = {}
    trigger = "PLANT_Tick"  # the host starts tick k when on_bench_tick(k) has set last_tick_seen

    def __init__(self, proto: Protocol, node: str, log: str | Path, io_per_tick: int = 1) -> None:
        if io_per_tick > 1 and node in ("ecu1", "ecu2"):  # stepped per io period, on its sense frame
            sense = f"PLANT_M{node[-1]}_Sense"
            self.inputs = {sense: 0}
            self.io_inputs = frozenset({sense})
            self.io_per_tick = io_per_tick
            self.trigger = None
        super().__init__(proto)
        self.name = node
        self.before_start, self.by_tick, self.by_io = recorded_frames(proto, log, node, self.io_per_tick)
        self._ticks = sorted(self.by_tick)  # realtime may skip ticks: step(k) sends every tick <= k
        self._next = 0
        self._io_periods = sorted(self.by_io)
        self._next_io = 0
        self._armed = False
        self.frames_replayed = 0

    def on_handshake(self) -> list[Outgoing]:
        if self._armed:
            return []
        self._armed = True
        self.frames_replayed += len(self.before_start)
        return list(self.before_start)

    def on_bench_tick(self, k: int) -> None:
        self.last_tick_seen = max(self.last_tick_seen, k)

    def step(self, k: int, realtime: bool = False) -> list[Outgoing]:
        out: list[Outgoing] = []
        while self._next < len(self._ticks) and self._ticks[self._next] <= k:
            out += self.by_tick.pop(self._ticks[self._next])
            self._next += 1
        self.frames_replayed += len(out)
        return out

    def io_step(self, j: int, realtime: bool = False) -> list[Outgoing]:
        """Io period j (two-rate ECU): its recorded io frames of every io period <= j (realtime may skip
        some), then, at j = k N, its frames of tick k; sense frames up to j are dropped (never read)."""
        out: list[Outgoing] = []
        while self._next_io < len(self._io_periods) and self._io_periods[self._next_io] <= j:
            out += self.by_io.pop(self._io_periods[self._next_io])
            self._next_io += 1
        self.frames_replayed += len(out)
        k, sub = divmod(j, self.io_per_tick)
        if sub == 0:
            out += self.step(k, realtime)
        for queue in self.pending.values():
            while queue and queue[0].tick is not None and queue[0].tick <= j:
                queue.popleft()
        return out

    def heartbeat(self, k: int, name: str | None = None) -> list[Outgoing]:
        return []  # the recorded heartbeats are replayed at their ticks

    def stats(self) -> dict:
        out = super().stats()
        out["replayed_node"] = self.name
        out["frames_replayed"] = self.frames_replayed
        out["frames_left"] = sum(len(v) for v in self.by_tick.values()) + sum(
            len(v) for v in self.by_io.values()
        )
        return out
