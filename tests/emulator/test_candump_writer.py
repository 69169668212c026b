"""The run directory's can.log writer: its cached-head lines equal `format_message`'s for every frame kind."""

import io
import random

import can
import pytest

from emulator.nodes.candump_writer import CandumpWriter
from emulator.protocol.candump import CandumpFormatError, format_message


def _random_frames(n: int) -> list[can.Message]:
    rng = random.Random(1)
    frames = []
    for _ in range(n):
        fd = rng.random() < 0.5
        extended = rng.random() < 0.2
        size = rng.choice([0, 1, 8, 12, 16, 64]) if fd else rng.randint(0, 8)
        frames.append(
            can.Message(
                timestamp=1.7e9 + rng.random() * 10,
                arbitration_id=rng.randrange(1 << (29 if extended else 11)),
                is_extended_id=extended,
                is_fd=fd,
                bitrate_switch=fd and rng.random() < 0.7,
                error_state_indicator=fd and rng.random() < 0.2,
                data=bytes(rng.randrange(256) for _ in range(size)),
                channel=rng.choice([None, "vcan0", "vcan1"]),
                is_error_frame=rng.random() < 0.02,
                is_remote_frame=not fd and rng.random() < 0.02,
            )
        )
    return frames


def test_the_writer_prints_exactly_the_candump_line_of_every_frame():
    frames = _random_frames(3000)
    out = io.StringIO()
    writer = CandumpWriter(out, channel="sbw")
    for msg in frames:
        writer.on_message_received(msg)
    assert out.getvalue() == "".join(format_message(msg, "sbw") + "\n" for msg in frames)


def test_a_classical_frame_of_nine_bytes_is_refused_and_nothing_is_written():
    out = io.StringIO()
    writer = CandumpWriter(out, channel="sbw")
    writer.on_message_received(can.Message(arbitration_id=0x10, data=bytes(8), is_extended_id=False))
    written = out.getvalue()
    with pytest.raises(CandumpFormatError):
        writer.on_message_received(can.Message(arbitration_id=0x10, data=bytes(9), is_extended_id=False))
    assert out.getvalue() == written
