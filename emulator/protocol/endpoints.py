"""Per-message send and receive endpoints: the codec plus, for protected messages, AUTOSAR E2E P01.

A `Sender` owns the alive counter of one message of one node; a `Receiver` owns the profile check,
the state machine, the timeout and the outcome counts of one message at one node (see `e2e`).
Unprotected messages (plant, injector) use the same classes without CRC and counter: every frame that
decodes is OK, a cycle without one is NONEWDATA, and the state machine and timeout work the same.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import e2e.p01 as _p01

from emulator.protocol.codec import FastCodec
from emulator.protocol.e2e import (
    COUNTER_MODULUS,
    E2EConfig,
    E2ECounts,
    E2EState,
    E2EStateMachine,
    P01Checker,
    P01Status,
    p01_protect,
)
from emulator.protocol.errors import SignalRangeError, SignalSetError
from emulator.protocol.record_codec import RecordCodec

_p01_protect = _p01.e2e_p01_protect
# the per-frame fast path's constants (module globals: no Enum attribute lookup per frame)
_OK = P01Status.OK
_OK_KEY = P01Status.OK._value_
_VALID = E2EState.VALID
#: `counter - last_counter` of the next frame in sequence ((delta % COUNTER_MODULUS) == 1 for counters 0..14)
_NEXT_COUNTER_DELTAS = frozenset({1, 1 - COUNTER_MODULUS})


@dataclass(frozen=True)
class E2EFields:
    """Where the E2E header of a protected message lives (names of its CRC and counter signals)."""

    data_id: int
    crc_signal: str
    counter_signal: str


class Sender:
    """Encodes one message; protected ones get this sender's next alive counter and the P01 CRC."""

    def __init__(
        self,
        codec: FastCodec,
        e2e: E2EFields | None = None,
        first_counter: int = 0,
        record: RecordCodec | None = None,
    ) -> None:
        """`record`: the message's tuple codec, for `encode_record` (None: that method is not available)."""
        self.codec = codec
        self.e2e = e2e
        self.counter = first_counter % COUNTER_MODULUS  # counter of the next frame
        self.frames_sent = 0
        self._encode_saturating = codec._encode_saturating
        self.record: RecordCodec | None = None
        self._encode_record: Callable | None = None
        if record is not None:
            self.attach_record(record)
        self._data_id = e2e.data_id if e2e is not None else None

    def attach_record(self, record: RecordCodec) -> None:
        """Encode from tuples from now on too (`encode_record`), with the same alive counter."""
        if record.message_name != self.codec.message_name:
            raise ValueError(f"record codec of {record.message_name}, not of {self.codec.message_name}")
        self.record = record
        self._encode_record = record.encode_saturating

    def encode_record(self, values: tuple) -> bytes:
        """Payload of the next frame from its values in `record.fields` order (the E2E CRC and counter left
        out), saturated as `encode(..., saturate=True)` does; protected messages get this sender's next
        alive counter and the P01 CRC. The io-rate path (one call per frame, no dict)."""
        encode, record = self._encode_record, self.record
        if encode is None or record is None:
            raise SignalSetError(f"{self.message_name}: this sender has no record codec")
        try:
            data = encode(*values)
        except TypeError as exc:  # a wrong number of values, or one that is not a number
            raise record.value_error(values) from exc
        data_id = self._data_id
        if data_id is not None:
            c = self.counter
            # `p01_protected(data, data_id, c)` inline (per io frame: a Python call fewer)
            buffer = bytearray(data)
            buffer[1] |= c
            _p01_protect(buffer, data_id, increment_counter=False)  # mode BOTH: the default (e2e.py)
            data = bytes(buffer)
            self.counter = (c + 1) % COUNTER_MODULUS
        self.frames_sent += 1
        return data

    def frame_sent(self) -> None:
        """A frame with this sender's alive counter `counter` was built elsewhere (a compiled kernel,
        `emulator.protocol.frame_kernel`): count it, and the next frame takes the next counter."""
        self.counter = (self.counter + 1) % COUNTER_MODULUS
        self.frames_sent += 1

    @property
    def message_name(self) -> str:
        return self.codec.message_name

    def encode(
        self, signals: Mapping[str, float | int | str], *, counter: int | None = None, saturate: bool = False
    ) -> bytes:
        """Payload of the next frame. `counter` overrides the alive counter (rest-bus faults); the sequence
        then continues after it. `saturate`: float values are clipped to their DBC range first (non-finite
        -> 0.0), in the codec's one generated function (`FastCodec.encode_saturating`)."""
        e2e = self.e2e
        if e2e is not None and (e2e.crc_signal in signals or e2e.counter_signal in signals):
            raise SignalSetError(
                f"{self.message_name}: {e2e.crc_signal} and {e2e.counter_signal} "
                "are set by the sender, do not pass them"
            )
        if saturate:
            try:  # the codec's generated function directly (per frame); its wrapper names a bad signal set
                data = self._encode_saturating(signals)  # CRC and counter left 0
            except (KeyError, TypeError):
                data = self.codec.encode_saturating(signals)  # raises SignalSetError / SignalRangeError
        elif e2e is None:
            data = self.codec.encode(signals)
        else:
            data = self.codec.encode({**signals, e2e.crc_signal: 0, e2e.counter_signal: 0})
        if e2e is not None:
            c = self.counter if counter is None else counter
            buffer = bytearray(data)
            p01_protect(buffer, e2e.data_id, c)
            data = bytes(buffer)
            self.counter = (c + 1) % COUNTER_MODULUS
        self.frames_sent += 1
        return data


class RxResult(NamedTuple):
    """Outcome of one received frame (a tuple: one is made per received frame, and a frozen dataclass's
    `__init__` cost a third of the receive)."""

    status: P01Status
    state: E2EState
    #: decoded values (None when the CRC failed or a value was out of range): a dict, or the message's
    #: named tuple for a receiver built with a record codec
    signals: Any
    #: CRC good, new data in sequence (OK, OKSOMELOST, INITIAL) and every value in range
    usable: bool

    @property
    def valid(self) -> bool:
        """Usable and the state machine is VALID: what a control law may consume without second thoughts."""
        return self.usable and self.state is E2EState.VALID


class Receiver:
    """Receive side of one message at one node: decode, E2E check, state machine, timeout, counts.

    Call `receive(data, now_s)` for every frame of the message, and `poll(now_s)` once per receive cycle
    (once per tick) after that cycle's frames. `now_s` is bench time, never a wall clock.
    """

    def __init__(
        self,
        codec: FastCodec,
        e2e: E2EFields | None,
        config: E2EConfig,
        timeout_s: float | None,
        record: RecordCodec | None = None,
    ) -> None:
        """`record`: decode into the message's named tuple (its tuple codec) instead of a dict."""
        self.codec = codec
        self.e2e = e2e
        self.config = config
        self.timeout_s = timeout_s
        self.checker = P01Checker(e2e.data_id, config.max_delta_counter_init) if e2e else None
        self.machine = E2EStateMachine(config)
        self.counts = E2ECounts()
        self.last_signals: Any = None
        #: the profile status and decoded values of the last frame received (`receive_values`)
        self.last_status: P01Status | None = None
        self.last_values: Any = None
        self.last_usable_s: float | None = None
        self._first_call_s: float | None = None
        self._frames_since_poll = 0
        self._timeout_reported = False
        #: a usable frame's `poll` cannot time out (`receive_cycle`)
        self._timeout_not_negative = timeout_s is None or timeout_s >= 0.0
        #: the codec's generated decode and range test, called directly per frame (`receive`)
        self._length = codec.length
        self._decode_frame = record.decode if record is not None else codec.decode_frame
        self._in_range = record.in_range if record is not None else codec._in_range
        self._check_range = record.check_range if record is not None else codec.check_range

    @property
    def message_name(self) -> str:
        return self.codec.message_name

    @property
    def state(self) -> E2EState:
        return self.machine.state

    def _touch(self, now_s: float) -> None:
        if self._first_call_s is None:
            self._first_call_s = now_s

    def receive(self, data: bytes | bytearray, now_s: float, crc_ok: bool | None = None) -> RxResult:
        """Check and decode one frame (raises only `FrameLengthError` for a payload of the wrong length).
        `crc_ok`: the P01 CRC result if the caller checked it already (`NodeLogic.receive` does, once)."""
        usable = self.receive_values(data, now_s, crc_ok) is not None
        status = self.last_status
        assert status is not None  # set by receive_values
        return RxResult(status, self.machine.state, self.last_values, usable)

    def receive_values(self, data: bytes | bytearray, now_s: float, crc_ok: bool | None = None) -> Any:
        """`receive` without the result tuple: the decoded values of a usable frame, else None; the
        profile status and the decoded values (also of an unusable frame) are `last_status` and
        `last_values` (the node's per-frame path, `NodeLogic.consume`)."""
        if self._first_call_s is None:  # `_touch`, inlined: this runs per frame
            self._first_call_s = now_s
        values: Any
        if len(data) != self._length:
            self.codec.decode(data)  # raises FrameLengthError: the frame is not this message
        values = self._decode_frame(data)
        self._frames_since_poll += 1
        checker = self.checker
        if checker is None:
            steady = self._in_range(values)
        else:
            # a protected frame whose CRC the caller found good and whose counter is its predecessor's + 1:
            # what `P01Checker.check` returns OK for (its sequence state updated as it would), when in range
            last = checker.last_counter
            steady = (
                crc_ok is True
                and last is not None
                and (data[1] & 0x0F) - last in _NEXT_COUNTER_DELTAS
                and self._in_range(values)
            )
            if steady:
                checker.last_counter = data[1] & 0x0F
                checker.max_delta_counter = checker.max_delta_counter_init
        if steady:
            # an OK frame in range (the io lines, 20,000 per s and motor: the sense frames have no E2E, the
            # duty frames are in sequence): usable
            self._take_steady(values, now_s)
            return values
        status = checker.check(data, crc_ok) if checker is not None else P01Status.OK
        usable = status is P01Status.OK or status is P01Status.OKSOMELOST or status is P01Status.INITIAL
        if status is P01Status.WRONGCRC:
            values = None
        elif usable and not self._in_range(values):
            try:
                self._check_range(values)  # names the value (raises)
            except SignalRangeError:
                self.counts.out_of_range += 1
                usable, values = False, None
        counts = self.counts
        counts.by_status[status._value_] += 1  # _value_: `.value` is a Python-level property
        if checker is not None:
            counts.lost_frames = checker.lost_frames
        self.machine.update(status)
        self.last_status = status
        self.last_values = values
        if usable:
            self.last_signals = values
            self.last_usable_s = now_s
            self._timeout_reported = False
            return values
        return None

    def _take_steady(self, values: Any, now_s: float) -> None:
        """An OK frame in range (in sequence, for a protected message): usable; the same counts, state
        machine step and fields as `receive_values`' general path."""
        self.counts.by_status[_OK_KEY] += 1
        machine = self.machine
        if not (machine.state is _VALID and machine.ok_count == machine.window_size):
            machine.update(_OK)  # the state machine's own steady state is this test too
        self.last_status = _OK
        self.last_values = self.last_signals = values
        self.last_usable_s = now_s
        self._timeout_reported = False

    def receive_decoded_cycle(self, values: Any, now_s: float) -> None:
        """`receive_cycle(data, now_s)` of a frame of an unprotected message that a compiled kernel decoded
        and found in range (`emulator.protocol.frame_kernel.unpack_frame`; `values`: its record): the
        receiver's state as `receive_cycle` leaves it for that frame. (A protected frame's counter
        sequence is checked here only: not for this.)"""
        if self.checker is not None:
            raise ValueError(f"{self.message_name}: a protected message's frames take receive_cycle")
        self._close_decoded_cycle(values, now_s)

    def receive_in_sequence_cycle(self, values: Any, counter: int, now_s: float) -> None:
        """`receive_cycle(data, now_s, True)` of a frame of a protected message whose CRC was good and that a
        compiled kernel decoded, found in range and in sequence after the checker's last counter
        (`emulator.protocol.frame_kernel.unpack_in_sequence`; `values`: its record, `counter`: its alive
        counter): the receiver's state as `receive_cycle` leaves it for that frame."""
        checker = self.checker
        if checker is None:
            raise ValueError(
                f"{self.message_name}: an unprotected message's frames take receive_decoded_cycle"
            )
        checker.last_counter = counter  # what `receive_values`' steady case does to the sequence state
        checker.max_delta_counter = checker.max_delta_counter_init
        self._close_decoded_cycle(values, now_s)

    def _close_decoded_cycle(self, values: Any, now_s: float) -> None:
        """A decoded steady frame's receive cycle: `receive_values`' steady case, then `poll`."""
        if self._first_call_s is None:
            self._first_call_s = now_s
        self._take_steady(values, now_s)
        if self._timeout_not_negative:
            self._frames_since_poll = 0  # `poll`: a frame came, the newest usable one is of now_s
            return
        self._frames_since_poll += 1
        self.poll(now_s)

    def receive_cycle(self, data: bytes | bytearray, now_s: float, crc_ok: bool | None = None) -> Any:
        """`receive_values(data, now_s, crc_ok)` then `poll(now_s)`: a receive cycle of exactly one frame (an
        io input's period), in one call. A usable frame's poll has nothing to do but close the cycle (the
        frame came, and it is no older than the timeout: it is now), so that case is one assignment."""
        values = self.receive_values(data, now_s, crc_ok)
        if values is not None and self._timeout_not_negative:
            self._frames_since_poll = 0  # `poll`: a frame came, the newest usable one is of now_s
            return values
        self.poll(now_s)
        return values

    def timed_out(self, now_s: float) -> bool:
        """No usable frame for more than `timeout_s` (from the first call if none ever came)."""
        if self.timeout_s is None:
            return False
        since = self.last_usable_s if self.last_usable_s is not None else self._first_call_s
        return since is not None and now_s - since > self.timeout_s + 1e-12

    def poll(self, now_s: float) -> E2EState:
        """End of a receive cycle: NONEWDATA if no frame came since the last poll, then the timeout."""
        if self._first_call_s is None:  # `_touch`, inlined: this runs per receive cycle
            self._first_call_s = now_s
        if self._frames_since_poll == 0:
            status = self.checker.no_new_data() if self.checker else P01Status.NONEWDATA
            self.counts.by_status[status._value_] += 1
            self.machine.update(status)
        self._frames_since_poll = 0
        if not self._timeout_reported and self.timeout_s is not None:
            # `timed_out`, inlined (per receive cycle: twice per io period and motor)
            since = self.last_usable_s if self.last_usable_s is not None else self._first_call_s
            if now_s - since > self.timeout_s + 1e-12:
                self._timeout_reported = True
                self.counts.timeouts += 1
                self.machine.force_invalid()
        return self.machine.state
