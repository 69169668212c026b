"""Frame faults on the wire: what the injector's gateway does to a frame in transit.

A node that a frame-fault rule targets is started on its own bus segment; the injector forwards that
segment to the main bus and passes every frame through `WireFaults.apply`. The victim is never told.
The same object runs in the offline runner (frames in transit between logics), so offline equals
lockstep also with frame faults.

Kinds (scenario `[[faults]]`, `message` = the DBC message name, active for t in [t, t + duration_s];
duration_s = 0 means the first matching frame at or after t only):

- `frame_drop`: the frame is not forwarded;
- `frame_corrupt`: one payload byte (seeded choice, never the CRC byte itself) is XOR-ed, so the CRC
  fails at the receiver (WRONGCRC);
- `frame_wrong_value`: signal `signal` is set to `value` and the E2E CRC recomputed with the frame's own
  counter: a valid CRC carrying a wrong value;
- `frame_repeat`: the previous frame of that message is sent again instead (stale counter: REPEATED);
- `frame_delay`: the frame is held for `delay_ticks` bench ticks.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from emulator.protocol import Protocol, ProtocolError
from emulator.protocol.bench import IO_RATE_MESSAGES
from emulator.scenario import Scenario


@dataclass
class FrameRule:
    kind: str
    message: str
    frame_id: int
    t_start: float
    t_end: float  # inclusive; == t_start for a one-shot rule
    one_shot: bool
    delay_ticks: int = 0
    signal: str | None = None
    value: float | None = None
    hits: int = 0


@dataclass
class WireCounters:
    forwarded: int = 0
    dropped: int = 0
    corrupted: int = 0
    wrong_value: int = 0
    repeated: int = 0
    delayed: int = 0


@dataclass
class WireFaults:
    """The frame-fault rules of a scenario, applied to frames in transit."""

    proto: Protocol
    tick_s: float
    rules: list[FrameRule]
    seed: int = 0
    counters: WireCounters = field(default_factory=WireCounters)
    #: io periods per CAN tick: io-segment frames are tagged with the io period index (two-rate bench)
    io_per_tick: int = 1

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.seed)
        self._last: dict[int, bytes] = {}
        self._by_id: dict[int, list[FrameRule]] = {}
        for rule in self.rules:
            self._by_id.setdefault(rule.frame_id, []).append(rule)

    @classmethod
    def from_scenario(cls, proto: Protocol, scenario: Scenario) -> WireFaults:
        rules = []
        for fault in scenario.faults:
            if not fault.is_frame_fault or fault.message is None:
                continue
            name = fault.message
            try:
                frame_id = proto.frame_id(name)
            except KeyError:
                from emulator.errors import UsageError

                raise UsageError(f"fault message '{name}' is not in dbc/") from None
            rules.append(
                FrameRule(
                    kind=fault.kind,
                    message=name,
                    frame_id=frame_id,
                    t_start=fault.t_s,
                    t_end=fault.t_s + fault.duration_s,
                    one_shot=fault.duration_s <= 0.0,
                    delay_ticks=fault.delay_ticks,
                    signal=fault.signal,
                    value=fault.value,
                )
            )
        return cls(
            proto=proto,
            tick_s=scenario.tick_s,
            rules=rules,
            seed=scenario.seed,
            io_per_tick=scenario.io_per_tick,
        )

    def _active(self, rule: FrameRule, t: float) -> bool:
        if t < rule.t_start - 1e-12:
            return False
        if rule.one_shot:
            return rule.hits == 0
        return t <= rule.t_end + 1e-12

    def tags_per_tick(self, name: str) -> int:
        """Tags per CAN tick of message `name`: an io-rate frame's tag counts io periods (docs/design.md,
        "Two rates"), every other frame's counts ticks (PLANT_Vehicle too, though it is on the io segment)."""
        return self.io_per_tick if name in IO_RATE_MESSAGES else 1

    def tag_time_s(self, name: str, tag: int) -> float:
        """Bench time (s) of a frame of `name` tagged `tag`: the time the rules' windows are matched on."""
        return tag * self.tick_s / self.tags_per_tick(name)

    def acting_rule(self, frame_id: int, t: float, has_previous: bool = True) -> FrameRule | None:
        """The rule that acts on the next frame of `frame_id` at bench time `t` (s), counted as a hit, or
        None (forwarded unchanged). The one evaluation of the rules: `apply` acts on what it returns, and
        the lockstep fault schedule (`emulator.runner.fault_schedule`) replays it on the frames a scenario
        will send. A repeat with no previous frame to repeat is passed over (the next active rule acts)."""
        for rule in self._by_id.get(frame_id, ()):
            if not self._active(rule, t):
                continue
            rule.hits += 1
            if rule.kind == "frame_repeat" and not has_previous:
                continue
            return rule
        return None

    def apply(self, frame_id: int, data: bytes, now_tick: int) -> list[tuple[bytes, int]]:
        """Frames to forward for one frame in transit: [(payload, release tick)], [] when dropped."""
        rules = self._by_id.get(frame_id)
        previous = self._last.get(frame_id)  # the last frame of this ID the gateway forwarded
        self._last[frame_id] = data  # what goes on (a drop puts `previous` back; a repeat keeps it)
        if not rules:
            self.counters.forwarded += 1
            return [(data, now_tick)]
        name = rules[0].message
        per_tick = self.tags_per_tick(name)
        try:
            tick = self.proto.peek_tick(name, data, reference_tick=now_tick * per_tick)
        except ProtocolError:
            tick = None
        t = self.tag_time_s(name, tick) if tick is not None else now_tick * self.tick_s
        rule = self.acting_rule(frame_id, t, has_previous=previous is not None)
        if rule is None:
            self.counters.forwarded += 1
            return [(data, now_tick)]
        if rule.kind == "frame_drop":
            self.counters.dropped += 1
            if previous is None:
                del self._last[frame_id]
            else:
                self._last[frame_id] = previous  # a repeat after a drop repeats what was on the wire
            return []
        if rule.kind == "frame_corrupt":
            self.counters.corrupted += 1
            corrupted = self._last[frame_id] = self._corrupt(data)
            return [(corrupted, now_tick)]
        if rule.kind == "frame_wrong_value":
            self.counters.wrong_value += 1
            changed = self._last[frame_id] = self.proto.with_signal(name, data, rule.signal, rule.value)
            return [(changed, now_tick)]
        if rule.kind == "frame_repeat" and previous is not None:  # (acting_rule saw to the previous frame)
            self.counters.repeated += 1
            self._last[frame_id] = previous
            return [(previous, now_tick)]
        # frame_delay: held from its own tag's tick, not from when it reached the gateway (which, under
        # lockstep, may already have seen a later PLANT_Tick: nobody waits for a frame that is delayed)
        self.counters.delayed += 1
        sent_tick = tick // per_tick if tick is not None else now_tick
        return [(data, sent_tick + self.release_delay_ticks(rule))]

    @staticmethod
    def release_delay_ticks(rule: FrameRule) -> int:
        """CAN ticks a `frame_delay` rule holds a frame (at least one)."""
        return max(1, rule.delay_ticks)

    def _corrupt(self, data: bytes) -> bytes:
        buf = bytearray(data)
        index = 1 + int(self._rng.integers(0, max(1, len(buf) - 1))) if len(buf) > 1 else 0
        buf[index] ^= 1 << int(self._rng.integers(0, 8))
        return bytes(buf)
