"""The frame kernel (a payload packed and P01-protected inside a compiled kernel): the same bytes as the
record codec's saturating encode followed by the E2E library's protect, compiled and as plain Python, for
every message with a record codec, on random values (in range, beyond it, not finite)."""

import numpy as np
from e2e.p01 import e2e_p01_protect
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from emulator.protocol import Protocol, SignalLayout
from emulator.protocol.database import default_dbc_dir
from emulator.protocol.frame_kernel import (
    frame_layout,
    pack_frame,
    unpack_frame,
    unpack_in_sequence,
    value_slot,
)
from tests.emulator.protocol.test_record_codec import any_value  # the values the record codec is tested on

PROTO = Protocol.load(default_dbc_dir())  # module level: hypothesis strategies are built at import
RECORD_NAMES = tuple(n for n in PROTO.names if PROTO.has_record_codec(n))


def given_signals(name: str) -> list[SignalLayout]:
    record = PROTO.record_codec(name)
    by_name = {s.name: s for s in record.signals}
    return [by_name[f] for f in record.fields]


def cases():
    def for_message(name):
        values = st.tuples(*(any_value(s) for s in given_signals(name)))
        return st.tuples(st.just(name), values, st.integers(0, 14))

    return st.sampled_from(RECORD_NAMES).flatmap(for_message)


def reference_payload(name: str, values: tuple, counter: int) -> bytes:
    data = bytearray(PROTO.record_codec(name).encode_saturating(*values))
    data_id = PROTO.data_id(name)
    if data_id is not None:
        data[1] |= counter
        e2e_p01_protect(data, data_id, increment_counter=False)
    return bytes(data)


def kernel_payload(pack, layout, name: str, values: tuple, counter: int) -> bytes:
    for i, v in enumerate(values):
        layout[value_slot(i)] = float(v)
    out = bytearray(PROTO.spec(name).length)
    assert pack(layout, out, counter)
    return bytes(out)


@settings(max_examples=1500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases())
def test_packed_frames_equal_the_record_codec_and_the_e2e_library(case):
    name, values, counter = case
    layout = frame_layout(PROTO.spec(name).length, PROTO.data_id(name), given_signals(name))
    expected = reference_payload(name, values, counter)
    assert kernel_payload(pack_frame, np.array(layout), name, values, counter) == expected
    plain = getattr(pack_frame, "py_func", pack_frame)
    assert kernel_payload(plain, list(layout), name, values, counter) == expected


def test_a_raw_value_beyond_its_field_is_refused():
    """A DBC range wider than the signal's bits: the kernel returns False (its caller lets the record codec
    raise), it does not wrap the value."""
    wide = SignalLayout("X", 8, 8, False, 1, 0, 0, 1000, None)
    layout = np.array(frame_layout(4, None, [wide]))
    layout[value_slot(0)] = 700.0
    assert not pack_frame(layout, bytearray(4), 0)
    layout[value_slot(0)] = 200.0
    out = bytearray(4)
    assert pack_frame(layout, out, 0) and bytes(out) == b"\x00\xc8\x00\x00"


UNPROTECTED_NAMES = tuple(n for n in RECORD_NAMES if PROTO.data_id(n) is None)


@settings(max_examples=800, deadline=None)
@given(st.sampled_from(UNPROTECTED_NAMES), st.data())
def test_unpacked_frames_equal_the_record_decode_on_random_payloads(name, data):
    payload = data.draw(st.binary(min_size=PROTO.spec(name).length, max_size=PROTO.spec(name).length))
    record = PROTO.record_codec(name)
    expected = record.decode(payload)
    layout = frame_layout(PROTO.spec(name).length, None, given_signals(name))
    plain = getattr(unpack_frame, "py_func", unpack_frame)
    for unpack, array in ((unpack_frame, np.array(layout)), (plain, list(layout))):
        in_range = unpack(array, payload)
        assert in_range == record.in_range(expected)
        assert [array[value_slot(i)] for i in range(len(expected))] == list(expected)


def test_a_receiver_left_by_a_decoded_cycle_as_by_its_own():
    """`receive_decoded_cycle` (a kernel decoded the frame, in range) leaves the receiver as
    `receive_cycle` does, frame by frame, a missing frame between."""
    name = "PLANT_M1_Sense"
    record = PROTO.record_codec(name)
    own, decoded = (PROTO.receiver(name, 0.003, record=True) for _ in range(2))
    values = (5, 1.5, -0.5, -1.0, 0.25, 10.0, 0.5, 48, 0)
    payload = record.encode_saturating(*values)
    for n in range(12):
        now = n * 5e-5
        if n == 6:
            own.poll(now), decoded.poll(now)
            continue
        own.receive_cycle(payload, now)
        decoded.receive_decoded_cycle(record.decode(payload), now)
        for receiver in (own, decoded):
            assert receiver.last_values == record.decode(payload)
        assert own.counts.as_dict() == decoded.counts.as_dict()
        assert (own.state, own.last_usable_s, own._frames_since_poll) == (
            decoded.state,
            decoded.last_usable_s,
            decoded._frames_since_poll,
        )


PROTECTED_NAMES = tuple(n for n in RECORD_NAMES if PROTO.data_id(n) is not None)


@settings(max_examples=800, deadline=None)
@given(st.sampled_from(PROTECTED_NAMES), st.integers(0, 14), st.data())
def test_unpacked_protected_frames_are_steady_as_the_receiver_finds_them(name, last_counter, data):
    """`unpack_in_sequence` on random payloads (CRC taken as good) and a random last counter: steady exactly
    when `Receiver.receive_values` takes its steady case (next counter, every value in range, the counter's
    own DBC range too), the values then the record's decode; compiled and as plain Python."""
    record = PROTO.record_codec(name)
    length = PROTO.spec(name).length
    payload = data.draw(st.binary(min_size=length, max_size=length))
    receiver = PROTO.receiver(name, 0.01, record=True)
    assert receiver.checker is not None
    receiver.checker.last_counter = last_counter
    expected = receiver.receive_values(payload, 0.0, True)
    steady = expected is not None and receiver.counts.as_dict()["OK"] == 1
    in_sequence = (payload[1] & 0x0F) - last_counter in (1, -14)
    assert steady == (in_sequence and record.in_range(record.decode(payload)))
    layout = frame_layout(length, PROTO.data_id(name), list(record.signals))
    plain = getattr(unpack_in_sequence, "py_func", unpack_in_sequence)  # (it calls the compiled unpack_frame)
    for unpack, array in ((unpack_in_sequence, np.array(layout)), (plain, np.array(layout))):
        assert unpack(array, payload, last_counter) == steady
        if steady:
            assert tuple(array[value_slot(i)] for i in range(len(record.signals))) == expected
        assert not unpack(array, payload + b"\x00", last_counter)  # not the message's length


def test_a_receiver_left_by_an_in_sequence_cycle_as_by_its_own():
    """`receive_in_sequence_cycle` (a kernel decoded a protected frame with a good CRC, in sequence and in
    range) leaves the receiver as `receive_cycle` does, frame by frame over a counter wrap, a missing
    frame between (the general path's frames around it: INITIAL, NONEWDATA, OKSOMELOST)."""
    name = "ECU1_Duty"
    record = PROTO.record_codec(name)
    sender = PROTO.sender(name, record=True)
    own, decoded = (PROTO.receiver(name, 0.003, record=True) for _ in range(2))
    for n in range(40):
        now = n * 5e-5
        payload = sender.encode_record((1, n, 0.25, 0.5, 0.75))
        if n in (20, 21):  # lost: the next frame is OKSOMELOST, on the general path
            own.poll(now), decoded.poll(now)
            continue
        own.receive_cycle(payload, now, True)
        checker = decoded.checker
        assert checker is not None
        values = record.decode(payload)
        if checker.last_counter is not None and (payload[1] & 0x0F) - checker.last_counter in (1, -14):
            decoded.receive_in_sequence_cycle(values, payload[1] & 0x0F, now)
        else:
            decoded.receive_cycle(payload, now, True)
        assert own.last_values == decoded.last_values == values
        assert own.counts.as_dict() == decoded.counts.as_dict()
        assert own.checker is not None
        assert (own.checker.last_counter, own.checker.max_delta_counter) == (
            checker.last_counter,
            checker.max_delta_counter,
        )
        assert (own.state, own.last_usable_s, own._frames_since_poll, own.machine.ok_count) == (
            decoded.state,
            decoded.last_usable_s,
            decoded._frames_since_poll,
            decoded.machine.ok_count,
        )
    assert own.counts.as_dict()["OKSOMELOST"] == 1
