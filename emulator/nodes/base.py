"""The small base every bench node builds on: frames in, frames out, on the tick.

A node's *logic* never touches a bus. A host (`emulator.runner.host` on a python-can bus, or the
offline runner with no bus at all) delivers every received frame to `NodeLogic.receive`, decides when tick
`k` may run (lockstep: when `missing_inputs(k)` is empty or its wait timed out; realtime: at once) and
sends what `step(k)` returns. Because the logic only ever sees frames and ticks, the same object runs in
the offline simulator, on python-can's virtual bus and as an OS process on vcan0, unchanged.

Tick rule (docs/design.md, one place): at tick k a node uses the plant frames tagged k and the node
frames (supervisor command, ECU status) tagged k-1.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from e2e.p01 import e2e_p01_check as _p01_check

from emulator.protocol import Protocol, ProtocolError, p01_crc_ok, unwrap_tick
from emulator.protocol.bench import HEARTBEAT_OF, NODE_READY, NODE_RUNNING, PROTOCOL_VERSION


class Outgoing(NamedTuple):
    """A frame a node wants sent: message name and already-encoded payload (a tuple: one per frame)."""

    name: str
    frame_id: int
    data: bytes
    is_fd: bool


class Pending(NamedTuple):
    """A received frame waiting to be consumed at its tick (a tuple: one is made per received frame)."""

    tick: int | None
    data: bytes
    #: the P01 CRC was checked once, on arrival (True for unprotected messages)
    crc_ok: bool
    #: a frame that arrived in place of the one tagged `tick` but is not it: its CRC failed (no trustworthy
    #: tag) or it repeats its predecessor's tag (a stale repeat); it is due as that frame, never "present"
    stand_in: bool = False


#: `tuple.__new__(Cls, (fields...))` builds a NamedTuple without its Python-level `__new__` frame (measured
#: 0.37 vs 0.51 us per Pending); used where one is made per io frame, with every field given
_tuple_new = tuple.__new__


@dataclass
class InputState:
    """Per-input bookkeeping for lockstep waiting: an input whose frames stop coming is not waited for."""

    consecutive_missing: int = 0
    absent: bool = False


@dataclass
class RxCounters:
    frames: int = 0
    unknown_id: int = 0
    bad_length: int = 0
    bad_payload: int = 0
    #: io frames whose tag is implausible (a corrupted Tick on an unprotected line): not used, counted
    bad_tag: int = 0
    ignored: int = 0
    late_or_missing: dict[str, int] = field(default_factory=dict)


class _RxLayout(NamedTuple):
    """Where an input's tick sits in its payload, and its E2E data ID (None: unprotected)."""

    name: str
    length: int
    data_id: int | None
    #: the bytes [tick_first_byte, tick_end_byte) of the payload that hold the Tick signal, and its shift
    #: and mask within them (read without turning the whole payload into one integer)
    tick_first_byte: int
    tick_end_byte: int
    tick_shift: int
    tick_mask: int
    #: width of the Tick signal; 0 when the message has none (the frame is then due at once)
    tick_bits: int
    #: tags per CAN tick: 1 for CAN-cycle messages, io periods per tick for io messages (their tag is the
    #: io period index, unwrapped against now_tick * tags_per_tick)
    tags_per_tick: int

    @classmethod
    def of(cls, proto: Protocol, name: str, tags_per_tick: int = 1) -> _RxLayout:
        spec = proto.spec(name)
        if spec.tick_signal is None:
            return cls(name, spec.length, proto.data_id(name), 0, 0, 0, 0, 0, tags_per_tick)
        tick = proto.codec(name).layout(spec.tick_signal)
        if not tick.is_identity or tick.signed:
            raise ValueError(f"{name}: the Tick signal must be an unsigned integer with scale 1")
        return cls(
            name,
            spec.length,
            proto.data_id(name),
            tick.start // 8,
            -(-(tick.start + tick.length) // 8),
            tick.start % 8,
            (1 << tick.length) - 1,
            tick.length,
            tags_per_tick,
        )


#: after this many consecutive timed-out waits an input is treated as absent (not waited for) until
#: one of its frames is taken again (see NodeLogic.take)
ABSENT_AFTER_MISSES = 2
#: how many ticks late an absent input's frames are used (deterministic return of a silent sender)
RETURN_DELAY_TICKS = 2
#: an io frame's tag may lead its sender's last accepted one by at most this many CAN ticks of io periods
IO_TAG_WINDOW_TICKS = 4


class NodeLogic(ABC):
    """Base of plant, ecu, supervisor, injector logic.

    Subclasses set `name`, `inputs` (message name -> tick offset: 0 for plant frames of the same tick, -1
    for node frames of the previous tick, None for untagged event frames) and `trigger` (the message whose
    arrival for a new tick starts that tick; None for the plant, which is the clock).
    """

    name: str = "node"
    tick_s: float = 1e-3
    inputs: dict[str, int | None] = {}
    trigger: str | None = None
    #: inputs tagged with the io period index (two-rate bench) instead of the CAN tick
    io_inputs: frozenset[str] = frozenset()
    #: io periods per CAN tick (1: the single-rate bench)
    io_per_tick: int = 1

    def __init__(self, proto: Protocol) -> None:
        self.proto = proto
        self.pending: dict[str, deque[Pending]] = {name: deque() for name in self.inputs}
        self.input_state: dict[str, InputState] = {name: InputState() for name in self.inputs}
        self.rx = RxCounters()
        #: frame ID -> what `receive` needs to file a frame, looked up once here instead of per frame
        self._rx_layout = {
            proto.frame_id(name): _RxLayout.of(proto, name, self.io_per_tick if name in self.io_inputs else 1)
            for name in self.inputs
        }
        self.last_tick_seen = -1
        #: two-rate bench: the io input whose arrival starts an io period (offset 0: the ECU's sense
        #: frame), and the newest io period index it has brought; None / -1 when there is none
        self.io_trigger = next((n for n in sorted(self.io_inputs) if self.inputs.get(n) == 0), None)
        self.last_io_seen = -1
        self._last_io_tag: dict[str, int] = {}
        #: CAN-cycle inputs: the tag of each one's newest frame (a stand-in's is its predecessor's + 1)
        self._last_tag: dict[str, int] = {}
        self._last_data: dict[str, bytes] = {}
        self._io_tag_suspect: dict[str, int] = {}  #: the last implausible io tag per input (resync)
        self._senders: dict = {}
        #: message -> its `record_encoder`: `encode_record`'s one lookup per io frame
        self._record_senders: dict[str, Callable[[tuple], Outgoing]] = {}
        #: what `missing_io_inputs` looks at per io input: (name, tick offset, pending queue, input state)
        self._io_waits = tuple(
            (name, self.inputs[name], self.pending[name], self.input_state[name])
            for name in self.io_inputs
            if self.inputs.get(name) is not None
        )
        #: frame ID -> the specialised `receive` of an io input (`_io_receive_function`)
        self._io_receive: dict[int, Callable[[int, bytes, int], None]] = {
            frame_id: self._io_receive_function(layout)
            for frame_id, layout in self._rx_layout.items()
            if layout.tags_per_tick > 1 and layout.tick_bits
        }

    # ----------------------------------------------------------------- reception (any thread of the host)
    def consumed_frame_ids(self) -> frozenset[int]:
        """Frame IDs of the messages this logic consumes (its `inputs`): what a host's bus filter passes."""
        return frozenset(self._rx_layout)

    def receive(self, frame_id: int, data: bytes, now_tick: int) -> None:
        """Store one received frame. Never raises on bad traffic: it is counted and ignored.

        The P01 CRC of a protected frame is checked here, once; the result travels with the frame to its
        receiver (`consume`), which does not compute it again."""
        io_receive = self._io_receive.get(frame_id)
        if io_receive is not None:  # an io input (two-rate bench): its own specialised path
            io_receive(frame_id, data, now_tick)
            return
        self.rx.frames += 1
        layout = self._rx_layout.get(frame_id)
        if layout is None:
            if not self.proto.knows(frame_id):
                self.rx.unknown_id += 1
            else:
                self.rx.ignored += 1
            return
        name, length, data_id, tick_first, tick_end, tick_shift, tick_mask, tick_bits, _ = layout
        if len(data) != length:
            self.rx.bad_length += 1
            return
        crc_ok = True if data_id is None else p01_crc_ok(data, data_id)
        tick = None
        stand_in = False
        if tick_bits and crc_ok:  # a CAN-cycle frame (io frames take `_io_receive_function`'s path)
            raw = (int.from_bytes(data[tick_first:tick_end], "little") >> tick_shift) & tick_mask
            tick = raw if tick_bits >= 32 else unwrap_tick(raw, now_tick, tick_bits)
            last = self._last_tag.get(name)
            if last is not None and tick <= last and data == self._last_data.get(name):
                tick = last + 1  # its predecessor's bytes again (frame_repeat): a stand-in for the next
                stand_in = True
            self._last_tag[name] = tick if last is None else max(last, tick)  # a late (delayed) frame
            self._last_data[name] = data
        elif tick_bits:
            # a CAN-cycle frame whose CRC fails carries no trustworthy tag: it stands in for the sender's next
            # frame (its predecessor's tag + 1), so the tick that takes it does not depend on when it arrived
            # (the sender's frames arrive in order); lockstep waits for it where the fault schedule says so
            tick = self._last_tag.get(name, -1) + 1
            self._last_tag[name] = tick
            stand_in = True
        if tick is not None:
            if name == self.trigger and tick > self.last_tick_seen:
                self.last_tick_seen = tick
            elif name == self.io_trigger and tick > self.last_io_seen:
                self.last_io_seen = tick
        # Pending(tick, data, crc_ok, stand_in), built without its __new__ frame (per frame)
        self.pending[name].append(_tuple_new(Pending, (tick, data, crc_ok, stand_in)))
        # an absent input becomes present again in take(), at a tick fixed by the frame's own tag, never
        # here: when a frame *arrives* depends on scheduling, and lockstep must not

    def receive_function(self, frame_id: int) -> Callable[[int, bytes, int], None]:
        """What `receive(frame_id, ...)` calls for this frame ID, for a host that routes one ID many times (the
        offline runner's io frames): the io input's specialised path, else `receive` itself."""
        return self._io_receive.get(frame_id, self.receive)

    def _io_receive_function(self, layout: _RxLayout) -> Callable[[int, bytes, int], None]:
        """`receive` of one io input (tagged with the io period index: 20,000 frames a second per motor at the
        default rate), with the layout's constants and the input's queue bound once and the tag's unwrap
        (`unwrap_tick`) and window test (`_plausible_io_tag`) inline. `receive` calls it for every frame of
        that ID; the offline runner calls it directly (`receive_function`).

        A CRC-protected io frame's tag is trustworthy when its CRC passes (a duty frame after a long gap,
        e.g. an ECU freeze, is no bad tag); only the unprotected sense line needs the window. An io frame
        whose CRC fails is due as the sender's next frame (its predecessor's tag + 1): io frames are
        pipelined (the next one may arrive before its receiver's io period), so "at once" would depend on
        scheduling; each sender's frames arrive in order, so this does not."""
        name, length, data_id, first, end, shift, mask, bits, per_tick = layout
        queue = self.pending[name]
        rx = self.rx
        last_tags = self._last_io_tag
        suspects = self._io_tag_suspect
        is_trigger = name == self.trigger  # (the CAN-cycle trigger: never an io input on the bench's nodes)
        is_io_trigger = name == self.io_trigger
        modulus = 1 << bits
        half = modulus >> 1
        window = IO_TAG_WINDOW_TICKS * per_tick
        wide = bits >= 32
        crc_check = _p01_check  # data ID mode BOTH: the library's default (emulator.protocol.e2e)

        def receive_io(frame_id: int, data: bytes, now_tick: int) -> None:
            rx.frames += 1
            if len(data) != length:
                rx.bad_length += 1
                return
            if data_id is not None and not crc_check(bytearray(data), data_id):  # `p01_crc_ok` inline
                # no trustworthy tag: due as the sender's next frame (see the general path of `receive`)
                tick = last_tags.get(name, -1) + 1
                last_tags[name] = tick
                queue.append(Pending(tick, data, False))
                return
            tick = (int.from_bytes(data[first:end], "little") >> shift) & mask
            if not wide:  # unwrap_tick(tick, now_tick * per_tick, bits)
                reference = now_tick * per_tick
                delta = (tick - reference) % modulus
                tick = reference + (delta - modulus if delta > half else delta)
            if data_id is None:  # the unprotected sense line: the tag window (`_plausible_io_tag`)
                last = last_tags.get(name)
                if last is None or last - per_tick < tick <= last + window:
                    if suspects:
                        suspects.pop(name, None)
                elif not self._plausible_io_tag(name, tick, per_tick):
                    rx.bad_tag += 1
                    return
            last_tags[name] = tick
            if is_trigger:
                if tick > self.last_tick_seen:
                    self.last_tick_seen = tick
            elif is_io_trigger and tick > self.last_io_seen:
                self.last_io_seen = tick
            queue.append(_tuple_new(Pending, (tick, data, True, False)))

        return receive_io

    def take(self, name: str, k: int, realtime: bool) -> list[Pending]:
        """Frames of `name` due at tick k, oldest first; all of them in realtime.

        Lockstep: tag <= k + offset. While an input is absent (its sender went silent, see
        `note_timeout`) it is not waited for and its frames are due `RETURN_DELAY_TICKS` later
        (tag <= k + offset - RETURN_DELAY_TICKS): a returning sender's first frames have then surely
        arrived when they are used, so the tick at which they count does not depend on thread or process
        scheduling. The first frame taken that way makes the input present again (waited for from the next
        tick on)."""
        queue = self.pending[name]
        offset = self.inputs[name]
        if realtime or offset is None:
            out = list(queue)
            queue.clear()
            return out
        state = self.input_state[name]
        if state.absent:  # the delay is physical time: RETURN_DELAY_TICKS CAN ticks also for an io input
            due = k + offset - RETURN_DELAY_TICKS * (self.io_per_tick if name in self.io_inputs else 1)
        else:
            due = k + offset
        if len(queue) == 1:  # the common case (one frame per input and period): no loop
            tick = queue[0][0]
            if tick is not None and tick > due:
                return []
            out = [queue.popleft()]
        else:
            out = []
            while queue and ((tick := queue[0][0]) is None or tick <= due):  # [0]: Pending.tick
                out.append(queue.popleft())
        if out:
            state.consecutive_missing = 0
            state.absent = False
        return out

    def consume(
        self, name: str, receiver, k: int, realtime: bool, period_s: float | None = None
    ) -> dict | None:
        """Run every frame of `name` due at tick k through its receiver (E2E check, state machine, counts),
        close the receive cycle, and return the newest usable signals, or None. For an io input, k is the
        io period index and `period_s` the io period."""
        now_s = k * (self.tick_s if period_s is None else period_s)
        newest = None
        if self.pending[name]:  # nothing due when nothing is pending (`take` would return [])
            for _, data, crc_ok, _ in self.take(name, k, realtime):
                try:
                    values = receiver.receive_values(data, now_s, crc_ok)
                except ProtocolError:
                    self.rx.bad_length += 1
                    continue
                if values is not None:
                    newest = values
        receiver.poll(now_s)
        return newest

    def io_consumer(self, name: str, receiver, period_s: float) -> Callable[[int, bool], Any]:
        """`consume(name, receiver, j, realtime, period_s)` of an io input (twice per io period on the plant,
        once on each ECU), with its queue, offset and state bound once: the common case, one pending frame
        that is due (lockstep or offline, the input present), is taken (`io_taker`) and run through the
        receiver in one `Receiver.receive_cycle` (`io_cycler`); anything else takes `consume` itself.
        Measured with `scripts/bench_io_period.py` (demo, sade-stsmc, CPU clock, medians of 3 against the
        code before): the sense frames' consume 8.0 -> 6.4 us per io period (both ECUs), the duty frames'
        8.6 -> 6.8."""
        take_io = self.io_taker(name)
        cycle_io = self.io_cycler(receiver, period_s)
        consume = self.consume

        def consume_io(j: int, realtime: bool) -> Any:
            pending = take_io(j, realtime)
            if pending is not None:
                return cycle_io(pending, j)
            return consume(name, receiver, j, realtime, period_s)

        return consume_io

    def io_taker(self, name: str) -> Callable[[int, bool], Pending | None]:
        """`take(name, j, realtime)`'s common case for an io input: the one pending frame, when it is due
        (lockstep or offline, the input present), taken off its queue; else None, nothing taken (the
        caller then takes `consume`'s general path)."""
        queue = self.pending[name]
        offset = self.inputs[name]
        state = self.input_state[name]
        if offset is None:
            raise ValueError(f"{name}: an untagged input has no io period")

        def take_io(j: int, realtime: bool) -> Pending | None:
            if len(queue) == 1 and not realtime and not state.absent:
                pending = queue[0]
                tick = pending[0]
                if tick is not None and tick <= j + offset:  # `take`'s one-frame case
                    queue.popleft()
                    state.consecutive_missing = 0
                    return pending
            return None

        return take_io

    def io_cycler(self, receiver, period_s: float) -> Callable[[Pending, int], Any]:
        """The receive cycle of io period j for the one frame `io_taker` took (`consume`'s per-frame
        handling and the cycle's close): its usable values, or None."""
        receive_cycle = receiver.receive_cycle
        rx = self.rx

        def cycle_io(pending: Pending, j: int) -> Any:
            try:
                return receive_cycle(pending[1], j * period_s, pending[2])
            except ProtocolError:
                rx.bad_length += 1
                receiver.poll(j * period_s)
                return None

        return cycle_io

    def events(self, name: str, k: int, realtime: bool) -> list[dict]:
        """Decoded event frames (untagged inputs such as the injector's) due at tick k; a frame whose values
        are out of range is counted and dropped."""
        codec = self.proto.codec(name)
        out = []
        for pending in self.take(name, k, realtime):
            try:
                out.append(codec.decode(pending.data, strict=True))
            except ProtocolError:
                self.rx.bad_payload += 1
        return out

    # ----------------------------------------------------------------- lockstep scheduling
    def missing_inputs(self, k: int) -> list[str]:
        """Inputs tick k still waits for in lockstep (tagged inputs whose frame of the due tick is absent)."""
        missing = []
        for name, offset in self.inputs.items():
            if offset is None or self.input_state[name].absent or name in self.io_inputs:
                continue
            due = k + offset
            if due < 0:
                continue
            if not any(p.tick is not None and p.tick >= due and not p.stand_in for p in self.pending[name]):
                missing.append(name)
        return missing

    def has_stand_in(self, name: str) -> bool:
        """Lockstep: whether a frame standing in for one of `name`'s (`Pending.stand_in`) has arrived and is
        not yet taken. Any such frame counts: it is filed under the receiver's last tag + 1, which after a
        dropped frame is one tick before the tag the schedule expects it at (the receiver cannot see the
        drop), and stand-ins are taken at their tick, so at most one is pending when a host waits."""
        return any(p.stand_in and p.tick is not None for p in self.pending[name])

    def has_frame(self, name: str, tag: int) -> bool:
        """Lockstep: whether `name`'s own frame tagged `tag` (e.g. a delayed one) is waiting to be taken."""
        return any(p.tick == tag and not p.stand_in for p in self.pending[name])

    def missing_io_inputs(self, j: int) -> list[str]:
        """Io inputs io period j still waits for in lockstep (two-rate bench): the frame tagged j + offset
        (or a later one: a frame lost on the way is then held, not waited for) has not arrived."""
        missing = []
        for name, offset, queue, state in self._io_waits:
            due = j + offset
            if due < 0 or state.absent:
                continue
            if queue:
                newest = queue[-1].tick  # nearly always the frame looked for (a sender's tags rise)
                if newest is not None and newest >= due:
                    continue
                if any(p.tick is not None and p.tick >= due for p in queue):
                    continue
            missing.append(name)
        return missing

    def note_timeout(self, names: list[str]) -> None:
        """The host waited its lockstep timeout for these inputs: count them, maybe stop waiting."""
        for name in names:
            self.rx.late_or_missing[name] = self.rx.late_or_missing.get(name, 0) + 1
            state = self.input_state[name]
            state.consecutive_missing += 1
            if state.consecutive_missing >= ABSENT_AFTER_MISSES:
                state.absent = True

    # ----------------------------------------------------------------- the tick
    @abstractmethod
    def step(self, k: int, realtime: bool = False) -> list[Outgoing]:
        """Run tick k on the inputs due; return the frames to send."""

    def io_step(self, j: int, realtime: bool = False) -> list[Outgoing]:
        """Two-rate bench: run io period j (a node with an `io_trigger`, e.g. the ECU); return its frames."""
        raise NotImplementedError(f"{self.name} has no io period step")

    def encode(self, name: str, signals: dict, *, saturate: bool = False) -> Outgoing:
        """Encode one frame; protected messages get this node's own E2E counter and CRC. `saturate`: float
        values are clipped to their DBC range first (non-finite -> 0.0), as `signals.clip_all` does."""
        entry = self._senders.get(name)
        if entry is None:
            entry = self._sender_entry(name)
        sender, frame_id, is_fd = entry
        return Outgoing(name, frame_id, sender.encode(signals, saturate=saturate), is_fd)

    def encode_record(self, name: str, values: tuple) -> Outgoing:
        """`encode(name, ..., saturate=True)` from the message's values in its record codec's field order
        (`record_fields(name)`): the io-rate frames' path, no dict per frame."""
        encoder = self._record_senders.get(name)
        if encoder is None:
            encoder = self.record_encoder(name)
        return encoder(values)

    def record_encoder(self, name: str) -> Callable[[tuple], Outgoing]:
        """`encode_record(name, values)` as a function of the values alone, for a node that sends `name`
        every io period (one call and one lookup fewer per frame); the same sender, so the same alive
        counter, whichever of the two is used."""
        encoder = self._record_senders.get(name)
        if encoder is not None:
            return encoder
        sender, frame_id, is_fd = self._senders.get(name) or self._sender_entry(name)
        if sender.record is None:  # built on first use: only the messages a node sends this way pay
            sender.attach_record(self.proto.record_codec(name))
        encode = sender.encode_record

        def encode_frame(values: tuple) -> Outgoing:
            return _tuple_new(Outgoing, (name, frame_id, encode(values), is_fd))  # per io frame

        self._record_senders[name] = encode_frame
        return encode_frame

    def record_fields(self, name: str) -> tuple[str, ...]:
        """The order of the values `encode_record(name, ...)` takes (the DBC's, E2E fields left out)."""
        return self.proto.record_codec(name).fields

    def _sender_entry(self, name: str) -> tuple:
        """This node's one sender of `name` (one alive counter, whichever encode is used), its frame ID and
        whether it is an FD frame."""
        entry = self._senders[name] = (
            self.proto.sender(name),
            self.proto.frame_id(name),
            self.proto.is_fd(name),
        )
        return entry

    # ----------------------------------------------------------------- bench hooks (hosts call these)
    def on_handshake(self) -> list[Outgoing]:
        """Frames to send before this node reports ready (the injector arms its faults here)."""
        return []

    def on_bench_tick(self, k: int) -> None:
        """PLANT_Tick(k) was seen (the injector times node faults on it)."""

    def _plausible_io_tag(self, name: str, tag: int, per_tick: int) -> bool:
        """Whether an io frame's tag fits its sender's sequence: after its last accepted tag, at most
        IO_TAG_WINDOW_TICKS CAN ticks of io periods ahead (frames lost in between are fine) and not
        before it by a tick. A sense line has no CRC, so one flipped bit in its Tick would otherwise file
        the frame thousands of io periods ahead, and every later frame behind it would be held (measured:
        200 held samples, the rest of a 0.03 s run, from one corrupted PLANT_M1_Sense). Two consecutive
        tags outside the window (a real jump, e.g. after a long gap) are accepted: the sequence resyncs."""
        last = self._last_io_tag.get(name)
        if last is None or last - per_tick < tag <= last + IO_TAG_WINDOW_TICKS * per_tick:
            if self._io_tag_suspect:  # nearly always empty: no pop per frame
                self._io_tag_suspect.pop(name, None)
            return True
        suspect = self._io_tag_suspect.get(name)
        self._io_tag_suspect[name] = tag
        return suspect is not None and tag == suspect + 1

    # ----------------------------------------------------------------- heartbeat
    @property
    def hello_name(self) -> str | None:
        return HEARTBEAT_OF.get(self.name)

    def hello(self, state: int = NODE_READY, name: str | None = None) -> Outgoing:
        """This node's heartbeat frame (NodeState ready: the answer to the plant's handshake); `name`
        overrides the message (a user's logic standing in for a bench node)."""
        return self.encode(name or self.hello_name, {"NodeState": state, "ProtocolVersion": PROTOCOL_VERSION})

    def heartbeat(self, k: int, name: str | None = None) -> list[Outgoing]:
        """The heartbeat due with PLANT_Tick(k): every GenMsgCycleTime (100 ms) of bench time, on the tick,
        so that the offline runner sends the same frames at the same ticks as a bus. A non-clock node's
        heartbeat of tick 0 is its answer to the plant's handshake, so it sends from the first period on;
        the plant (no handshake answer) from tick 0."""
        name = name or self.hello_name
        if name is None:
            return []
        period = self._hello_period_ticks(name)
        if k % period or (k == 0 and name != HEARTBEAT_OF["plant"]):
            return []
        return [self.hello(NODE_RUNNING, name)]

    def _hello_period_ticks(self, name: str) -> int:
        period = getattr(self, "_hello_period", None)
        if period is None:
            cycle_s = self.proto.spec(name).cycle_s or 0.1
            period = self._hello_period = max(1, int(round(cycle_s / self.tick_s)))
        return period

    def realtime_nap_s(self, k: int) -> float:
        """Realtime: how long the host may sleep after PLANT_Tick(k) without this node missing anything it
        does (0: not at all, the default; a node that computes on a trigger never naps)."""
        return 0.0

    def close(self) -> None:
        """The run is over (normally or not): close any file this node writes."""

    def stats(self) -> dict:
        """Counters for nodes.json."""
        return {
            "frames_received": self.rx.frames,
            "unknown_id": self.rx.unknown_id,
            "bad_length": self.rx.bad_length,
            "bad_payload": self.rx.bad_payload,
            "bad_tag": self.rx.bad_tag,
            "late_or_missing": dict(self.rx.late_or_missing),
        }
