"""`Receiver.receive_cycle` (one frame, then the cycle's close) against `receive_values` + `poll`, the two
calls it stands for, on the io lines' sequences: in-sequence frames, corrupted CRCs, repeated and skipped
counters, values out of range, silent cycles and a timeout."""

import random

import pytest

from emulator.protocol.errors import FrameLengthError

PERIOD_S = 5e-5


def _state(rx) -> tuple:
    return (
        rx.counts.as_dict(),
        rx.machine.state,
        rx.last_status,
        rx.last_values,
        rx.last_usable_s,
        rx._frames_since_poll,
        rx._timeout_reported,
    )


def _frames(proto, name: str, rng: random.Random, n: int) -> list[bytes | None]:
    """n receive cycles of `name`: mostly good frames in sequence, some corrupted, repeated, out of range,
    lost (a skipped counter) or absent (None: a silent cycle)."""
    sender = proto.sender(name)
    record = proto.record_codec(name)
    sender.attach_record(record)
    out: list[bytes | None] = []
    last = None
    for i in range(n):
        values = [
            rng.uniform(0.0, 1.0) if f.startswith("Duty") else rng.uniform(-5.0, 5.0) for f in record.fields
        ]
        values[record.fields.index("Tick")] = i & 0xFFFF
        if "GateEnable" in record.fields:
            values[record.fields.index("GateEnable")] = 1
        if "Vdc" in record.fields:
            values[record.fields.index("Vdc")] = 48.0
        if "DriverFault" in record.fields:
            values[record.fields.index("DriverFault")] = 0
        if "ThetaE" in record.fields:
            values[record.fields.index("ThetaE")] = abs(values[record.fields.index("ThetaE")])
        data = sender.encode_record(tuple(values))
        roll = rng.random()
        if roll < 0.05:
            out.append(None)
            continue
        if roll < 0.1:
            data = bytes([data[0] ^ 0x5A]) + data[1:]  # a corrupted first byte (the CRC, or the sense Tick)
        elif roll < 0.13 and last is not None:
            data = last  # a repeat
        elif roll < 0.16:
            sender.encode_record(tuple(values))  # one lost on the way: a skipped counter
        last = data
        out.append(data)
    return out


@pytest.mark.parametrize("name", ["ECU1_Duty", "PLANT_M2_Sense"])
@pytest.mark.parametrize("timeout_s", [None, 3e-3, 0.0])
def test_receive_cycle_is_receive_values_then_poll(proto, name, timeout_s):
    rng = random.Random(name + str(timeout_s))
    frames = _frames(proto, name, rng, 600)
    frames[300:400] = [None] * 100  # a silence longer than the timeout
    one = proto.receiver(name, timeout_s, record=True)
    two = proto.receiver(name, timeout_s, record=True)
    for j, data in enumerate(frames):
        now_s = j * PERIOD_S
        crc_ok = None if rng.random() < 0.5 else (data is not None and data[0] % 2 == 0)
        if data is None:
            one.poll(now_s)
            two.poll(now_s)
        else:
            expected = one.receive_values(data, now_s, crc_ok)
            one.poll(now_s)
            assert two.receive_cycle(data, now_s, crc_ok) == expected
        assert _state(two) == _state(one), j


def test_receive_cycle_raises_for_a_frame_of_the_wrong_length(proto):
    rx = proto.receiver("ECU1_Duty", 3e-3, record=True)
    with pytest.raises(FrameLengthError):
        rx.receive_cycle(bytes(5), 0.0)
