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
        return cls(proto=proto, tick_s=scenario.tick_s, rules=rules, seed=scenario.seed)

    def _active(self, rule: FrameRule, t: float) -> bool:
        if t < rule.t_start - 1e-12:
            return False
        if rule.one_shot:
            return rule.hits == 0
        return t <= rule.t_end + 1e-12

    def apply(self, frame_id: int, data: bytes, now_tick: int) -> list[tuple[bytes, int]]:
        """Frames to forward for one frame in transit: [(payload, release tick)], [] when dropped."""
        rules = self._by_id.get(frame_id)
        previous = self._last.get(frame_id)
        self._last[frame_id] = data
        if not rules:
            self.counters.forwarded += 1
            return [(data, now_tick)]
        name = rules[0].message
        try:
            tick = self.proto.peek_tick(name, data, reference_tick=now_tick)
        except ProtocolError:
            tick = None
        t = (tick if tick is not None else now_tick) * self.tick_s
        for rule in rules:
            if not self._active(rule, t):
                continue
            rule.hits += 1
            if rule.kind == "frame_drop":
                self.counters.dropped += 1
                return []
            if rule.kind == "frame_corrupt":
                self.counters.corrupted += 1
                return [(self._corrupt(data), now_tick)]
            if rule.kind == "frame_wrong_value":
                self.counters.wrong_value += 1
                return [(self.proto.with_signal(name, data, rule.signal, rule.value), now_tick)]
            if rule.kind == "frame_repeat" and previous is not None:
                self.counters.repeated += 1
                self._last[frame_id] = previous
                return [(previous, now_tick)]
            if rule.kind == "frame_delay":
                self.counters.delayed += 1
                return [(data, now_tick + max(1, rule.delay_ticks))]
        self.counters.forwarded += 1
        return [(data, now_tick)]

    def _corrupt(self, data: bytes) -> bytes:
        buf = bytearray(data)
        index = 1 + int(self._rng.integers(0, max(1, len(buf) - 1))) if len(buf) > 1 else 0
        buf[index] ^= 1 << int(self._rng.integers(0, 8))
        return bytes(buf)
