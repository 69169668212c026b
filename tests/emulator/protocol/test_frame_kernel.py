"""The frame kernel (a payload packed and P01-protected inside a compiled kernel): the same bytes as the
record codec's saturating encode followed by the E2E library's protect, compiled and as plain Python, for
every message with a record codec, on random values (in range, beyond it, not finite)."""

import numpy as np
from e2e.p01 import e2e_p01_protect
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from emulator.protocol import Protocol, SignalLayout
from emulator.protocol.database import default_dbc_dir
from emulator.protocol.frame_kernel import frame_layout, pack_frame, unpack_frame, value_slot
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
