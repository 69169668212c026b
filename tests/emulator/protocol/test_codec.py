"""The fast codec: round trips within half a step, identical to cantools, strict on send, robust on receive."""

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from emulator.protocol import (
    FrameLengthError,
    Protocol,
    ProtocolError,
    SignalRangeError,
    SignalSetError,
    UnknownMessageError,
)
from emulator.protocol.database import default_dbc_dir

PROTO = Protocol.load(default_dbc_dir())  # module level: hypothesis strategies are built at import
NAMES = PROTO.names


def signal_values(codec):
    """Strategy: a dict of in-range physical values for every signal of a codec."""
    parts = {}
    for s in codec.signals:
        if s.is_identity:
            parts[s.name] = st.integers(int(math.ceil(s.minimum)), int(math.floor(s.maximum)))
        else:
            parts[s.name] = st.floats(s.minimum, s.maximum, allow_nan=False, allow_infinity=False)
    return st.fixed_dictionaries(parts)


def messages_and_values():
    return st.sampled_from(NAMES).flatmap(lambda n: st.tuples(st.just(n), signal_values(PROTO.codec(n))))


@settings(max_examples=600, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(messages_and_values())
def test_round_trip_within_half_a_step(case):
    name, values = case
    codec = PROTO.codec(name)
    data = codec.encode(values)
    assert len(data) == PROTO.spec(name).length
    decoded = codec.decode(data)
    for s in codec.signals:
        assert abs(decoded[s.name] - values[s.name]) <= s.scale / 2 * (1 + 1e-9) + 1e-12, s.name


@settings(max_examples=600, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(messages_and_values())
def test_fast_codec_equals_cantools(case):
    name, values = case
    message = PROTO.message(name)
    fast = PROTO.codec(name).encode(values)
    assert fast == message.encode(values, strict=True)
    assert PROTO.codec(name).decode(fast) == message.decode(fast, decode_choices=False)


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(NAMES), st.data())
def test_fast_decode_equals_cantools_on_random_payloads(name, data):
    payload = data.draw(st.binary(min_size=PROTO.spec(name).length, max_size=PROTO.spec(name).length))
    assert PROTO.codec(name).decode(payload) == PROTO.message(name).decode(payload, decode_choices=False)


def test_enum_names_encode_like_their_numbers():
    codec = PROTO.codec("SUP_MotorCmd")
    base = {s.name: 0 for s in codec.signals}
    assert codec.encode({**base, "Mode": "single_ecu2"}) == codec.encode({**base, "Mode": 2})
    with pytest.raises(SignalRangeError):
        codec.encode({**base, "Mode": "sideways"})


@pytest.mark.parametrize("name", NAMES)
def test_out_of_range_and_non_finite_rejected_on_send(name):
    codec = PROTO.codec(name)
    sender = PROTO.sender(name)
    e2e = PROTO.spec(name).e2e
    base = {s.name: max(s.minimum, min(0, s.maximum)) for s in codec.signals}
    payload_signals = {
        k: v for k, v in base.items() if not e2e or k not in (e2e.crc_signal, e2e.counter_signal)
    }
    for s in codec.signals:
        if e2e and s.name in (e2e.crc_signal, e2e.counter_signal):
            continue
        step = max(s.scale, abs(s.maximum) * 1e-9)
        for bad in (s.maximum + step, s.minimum - step, math.nan, math.inf):
            with pytest.raises(SignalRangeError) as info:
                sender.encode({**payload_signals, s.name: bad})
            assert s.name in str(info.value) and name in str(info.value)
            assert isinstance(info.value, ProtocolError) and info.value.kind == "range"


def test_missing_and_unknown_signals_are_named():
    sender = PROTO.sender("ECU1_Duty")
    good = {"GateEnable": 1, "Tick": 3, "DutyA": 0.5, "DutyB": 0.5, "DutyC": 0.5}
    sender.encode(good)
    with pytest.raises(SignalSetError, match="missing DutyC"):
        sender.encode({k: v for k, v in good.items() if k != "DutyC"})
    with pytest.raises(SignalSetError, match="unknown DutyD"):
        PROTO.codec("ECU1_Duty").encode({**good, "ECU1_Duty_CRC": 0, "ECU1_Duty_Counter": 0, "DutyD": 1})
    with pytest.raises(SignalSetError, match="set by the sender"):
        sender.encode({**good, "ECU1_Duty_Counter": 3})
    with pytest.raises(SignalRangeError):
        sender.encode({**good, "DutyA": None})


@settings(max_examples=2000, deadline=None)
@given(st.integers(-10, 0x800), st.binary(max_size=72), st.booleans())
def test_random_frames_raise_only_documented_errors(frame_id, payload, strict):
    if frame_id < 0x7FF and PROTO.knows(frame_id) is False and frame_id % 3 == 0:
        frame_id = PROTO.frame_id(NAMES[frame_id % len(NAMES)])  # hit known IDs often
    try:
        name, values = PROTO.decode(frame_id, payload, strict=strict)
    except UnknownMessageError:
        assert not PROTO.knows(frame_id)
    except FrameLengthError:
        assert len(payload) != PROTO.spec(PROTO.name_of(frame_id)).length
    except SignalRangeError:
        assert strict
    else:
        assert len(payload) == PROTO.spec(name).length and set(values) == PROTO.codec(name).signal_names


@settings(max_examples=500, deadline=None)
@given(st.sampled_from(NAMES), st.binary(max_size=72), st.integers(0, 2**32))
def test_peek_tick_and_receivers_raise_only_length_errors(name, payload, reference):
    receiver = PROTO.receiver(name)
    try:
        tick = PROTO.peek_tick(name, payload, reference_tick=reference)
        result = receiver.receive(payload, now_s=0.0)
    except FrameLengthError:
        assert len(payload) != PROTO.spec(name).length
        return
    assert tick is None or isinstance(tick, int)
    assert result.usable in (True, False)
    receiver.poll(0.001)


def test_unknown_names_and_ids():
    with pytest.raises(UnknownMessageError):
        PROTO.frame_id("ECU3_Duty")
    with pytest.raises(KeyError):  # also a KeyError, for dict-style callers
        PROTO.codec("nope")
    with pytest.raises(UnknownMessageError):
        PROTO.name_of(0x7FF)
    assert not PROTO.knows(0x7FF)


def _wide_values(codec):
    """Strategy: every signal given, floats anywhere (out of range, NaN, +-inf, numpy floats), ints in range."""
    import numpy as np

    parts = {}
    for s in codec.signals:
        if s.is_identity:
            parts[s.name] = st.integers(int(math.ceil(s.minimum)), int(math.floor(s.maximum)))
        else:
            span = s.maximum - s.minimum
            plain = st.one_of(
                st.floats(s.minimum - span, s.maximum + span),
                st.sampled_from([math.nan, math.inf, -math.inf]),
            )
            parts[s.name] = st.one_of(plain, plain.map(np.float64))
    return st.fixed_dictionaries(parts)


@pytest.mark.parametrize("name", NAMES)
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_encode_saturating_is_clip_all_then_encode(name, data):
    from emulator.nodes.signals import clip_all

    codec = PROTO.codec(name)
    spec = PROTO.spec(name)
    values = data.draw(_wide_values(codec))
    expected = codec.encode(clip_all(PROTO, name, values))
    if spec.e2e is not None:  # the saturating variant leaves the CRC and counter to the sender
        for field in (spec.e2e.crc_signal, spec.e2e.counter_signal):
            values.pop(field)
        expected = codec.encode(
            {**clip_all(PROTO, name, values), spec.e2e.crc_signal: 0, spec.e2e.counter_signal: 0}
        )
    assert codec.encode_saturating(values) == expected


def test_encode_saturating_refuses_a_missing_or_unknown_signal():
    codec = PROTO.codec("PLANT_Vehicle")
    values = codec.decode(bytes(codec.length))
    del values["RackPos"]
    with pytest.raises(SignalSetError, match="missing RackPos"):
        codec.encode_saturating(values)
    with pytest.raises(SignalSetError, match="unknown Bogus"):
        codec.encode_saturating({**codec.decode(bytes(codec.length)), "Bogus": 1.0})
