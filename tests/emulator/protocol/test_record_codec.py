"""The record codec (tuples through one struct): the same bytes and values as the name-keyed codec and as
cantools, for every message it covers, on random values (in range, out of range, non-finite) and random
payloads; the same E2E protection as the dict path; clear errors."""

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from emulator.protocol import DbcError, Protocol, SignalLayout, SignalRangeError, SignalSetError
from emulator.protocol.bench import IO_RATE_MESSAGES
from emulator.protocol.database import default_dbc_dir
from emulator.protocol.record_codec import RecordCodec, tile_fields

PROTO = Protocol.load(default_dbc_dir())  # module level: hypothesis strategies are built at import
RECORD_NAMES = tuple(n for n in PROTO.names if PROTO.has_record_codec(n))


def e2e_names(name: str) -> tuple[str, ...]:
    e2e = PROTO.spec(name).e2e
    return (e2e.crc_signal, e2e.counter_signal) if e2e else ()


def any_value(s: SignalLayout):
    """A value the saturating encode must take like the dict path: in range, beyond it, or not finite for
    a scaled (float) signal; an in-range integer for an integer one."""
    if s.is_identity:
        return st.integers(int(math.ceil(s.minimum)), int(math.floor(s.maximum)))
    span = s.maximum - s.minimum
    return st.one_of(
        st.floats(s.minimum, s.maximum, allow_nan=False, allow_infinity=False),
        st.floats(s.minimum - span, s.maximum + span, allow_nan=False, allow_infinity=False),
        st.sampled_from([math.nan, math.inf, -math.inf, s.minimum, s.maximum]),
    )


def record_values():
    def for_message(name):
        codec = PROTO.codec(name)
        given_signals = [s for s in codec.signals if s.name not in e2e_names(name)]
        return st.tuples(st.just(name), st.tuples(*(any_value(s) for s in given_signals)))

    return st.sampled_from(RECORD_NAMES).flatmap(for_message)


def test_the_io_rate_messages_have_record_codecs():
    assert IO_RATE_MESSAGES <= set(RECORD_NAMES)
    assert PROTO.record_codec("PLANT_M1_Sense").fields == (
        "Tick", "Ia", "Ib", "Ic", "ThetaE", "OmegaM", "ThetaM", "Vdc", "DriverFault"
    )  # fmt: skip
    assert PROTO.record_codec("ECU1_Duty").fields == ("GateEnable", "Tick", "DutyA", "DutyB", "DutyC")


@settings(max_examples=1500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(record_values())
def test_record_encode_equals_the_dict_codec_and_cantools(case):
    name, values = case
    codec, record = PROTO.codec(name), PROTO.record_codec(name)
    signals = dict(zip(record.fields, values))
    data = record.encode_saturating(*values)
    assert data == codec.encode_saturating(signals)
    # cantools on the saturated values the dict codec put in (decoded back: exact multiples of the step)
    plain = {**codec.decode(data), **dict.fromkeys(e2e_names(name), 0)}
    assert data == PROTO.message(name).encode(plain, strict=True)


@settings(max_examples=800, deadline=None)
@given(st.sampled_from(RECORD_NAMES), st.data())
def test_record_decode_equals_the_dict_codec_and_cantools_on_random_payloads(name, data):
    payload = data.draw(st.binary(min_size=PROTO.spec(name).length, max_size=PROTO.spec(name).length))
    record = PROTO.record_codec(name).decode(payload)
    as_dict = PROTO.codec(name).decode(payload)
    assert record._asdict() == as_dict
    assert [type(v) for v in record] == [type(v) for v in as_dict.values()]  # ints stay ints
    assert record._asdict() == PROTO.message(name).decode(payload, decode_choices=False)
    assert PROTO.record_codec(name).in_range(record) == PROTO.codec(name)._in_range(as_dict)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(record_values())
def test_record_sender_equals_the_dict_sender_with_e2e(case):
    """Two senders of one message, one fed dicts, one tuples, give the same frames (counter and CRC
    included) over a counter wrap."""
    name, values = case
    by_dict, by_record = PROTO.sender(name), PROTO.sender(name, record=True)
    signals = dict(zip(by_record.record.fields, values))
    for _ in range(16):
        assert by_record.encode_record(values) == by_dict.encode(signals, saturate=True)


def test_record_receiver_gives_the_same_outcome_as_the_dict_receiver():
    name = "ECU1_Duty"
    sender = PROTO.sender(name, record=True)
    frames = [sender.encode_record((1, t, 0.25, 0.5, 0.75)) for t in range(6)]
    frames[2] = bytes([frames[2][0] ^ 0xFF]) + frames[2][1:]  # a corrupted CRC
    frames.insert(4, frames[3])  # a repeat
    by_dict, by_record = PROTO.receiver(name, 0.01), PROTO.receiver(name, 0.01, record=True)
    for i, frame in enumerate(frames):
        a, b = by_dict.receive(frame, i * 1e-3), by_record.receive(frame, i * 1e-3)
        assert (a.status, a.state, a.usable) == (b.status, b.state, b.usable)
        assert (a.signals is None) == (b.signals is None)
        if a.signals is not None:
            assert b.signals._asdict() == a.signals
    assert by_dict.counts.as_dict() == by_record.counts.as_dict()


def test_record_receiver_counts_out_of_range_values():
    """A frame whose value is beyond its DBC range (PLANT_Hello.NodeState raw 15, the table ends at 5) is
    counted and not usable, as on the dict path (the io frames' own signals span their whole raw range)."""
    payload = bytes([0x0F]) + bytes(PROTO.spec("PLANT_Hello").length - 1)
    by_dict, by_record = (
        PROTO.receiver("PLANT_Hello", record=False),
        PROTO.receiver("PLANT_Hello", record=True),
    )
    assert not PROTO.record_codec("PLANT_Hello").in_range(PROTO.record_codec("PLANT_Hello").decode(payload))
    assert by_record.receive_values(payload, 0.0) is None
    assert by_dict.receive(payload, 0.0).usable is False
    assert by_record.counts.as_dict() == by_dict.counts.as_dict()
    assert by_record.counts.out_of_range == 1


def test_bad_values_raise_clear_errors():
    sender = PROTO.sender("ECU1_Duty", record=True)
    with pytest.raises(SignalSetError, match="GateEnable, Tick, DutyA, DutyB, DutyC"):
        sender.encode_record((1, 0, 0.5, 0.5))  # one value short
    with pytest.raises(SignalRangeError, match="Tick"):
        sender.encode_record((1, 70000, 0.5, 0.5, 0.5))  # an integer beyond its range is not saturated
    with pytest.raises(SignalRangeError, match="DutyB"):
        sender.encode_record((1, 0, 0.5, None, 0.5))  # not a number
    assert sender.counter == 0 and sender.frames_sent == 0  # nothing was sent
    with pytest.raises(SignalSetError, match="no record codec"):
        PROTO.sender("ECU1_Duty").encode_record((1, 0, 0.5, 0.5, 0.5))


def test_a_message_that_does_not_tile_has_no_record_codec():
    """SUP_MotorCmd has signals that straddle bytes without a struct-sized field: the dict codec only."""
    assert not PROTO.has_record_codec("SUP_MotorCmd")
    with pytest.raises(DbcError, match="SUP_MotorCmd"):
        PROTO.record_codec("SUP_MotorCmd")
    odd = [SignalLayout("a", 4, 20, False, 1.0, 0.0, 0.0, float(2**20 - 1))]  # bits 4..23: 3 bytes
    assert tile_fields(odd, 3) is None
    assert RecordCodec.build("odd", 3, odd) is None
    grown = tile_fields(odd, 4)  # a 4-byte message: the field grows to one 32-bit word
    assert grown is not None and [(f.first_byte, f.size) for f in grown] == [(0, 4)]
