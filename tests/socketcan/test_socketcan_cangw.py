"""Kernel CAN gateway (can-gw, `cangw`) rules from vcan1 to vcan0: forward, drop, modify + CRC8.

The modify rules are the "valid CRC, wrong value" fault of the fault injector: the gateway changes a
signal and recomputes an AUTOSAR E2E Profile 01 CRC, checked here with the independent autosar-e2e
library. P01's CRC is the plain CRC-8 (polynomial 0x1D, start 0x00, no final XOR) over the data ID
(low byte, high byte) and data[1:]; cangw's CRC8 has no prefix bytes (its profile byte comes after
the data), so the data ID is folded into the start value: start = crc8(0x00, [id_low, id_high]).
"""

import can
import e2e.p01
import pytest
from socketcan_support import crc8_table

DATA_ID = 0x0123
TABLE = crc8_table(0x1D)


def _crc8(start: int, data) -> int:
    crc = start
    for byte in data:
        crc = TABLE[crc ^ byte]
    return crc


def _send(channel: str, messages) -> None:
    with can.Bus(interface="socketcan", channel=channel, fd=True) as bus:
        for message in messages:
            bus.send(message)


def test_forward_rule_copies_classical_and_fd_frames(
    vcan_channel, vcan_second_channel, cangw_rules, candump_capture
):
    cangw_rules.add("-s", vcan_second_channel, "-d", vcan_channel, "-e")
    cangw_rules.add("-X", "-s", vcan_second_channel, "-d", vcan_channel, "-e")
    capture = candump_capture(vcan_channel)
    _send(
        vcan_second_channel,
        [
            can.Message(arbitration_id=0x101, data=b"\x01\x02\x03", is_extended_id=False),
            can.Message(
                arbitration_id=0x102,
                data=bytes(range(48)),
                is_extended_id=False,
                is_fd=True,
                bitrate_switch=True,
            ),
        ],
    )
    capture.stop(expect=2)
    got = [(m.arbitration_id, bytes(m.data), m.is_fd) for m in capture.messages()]
    assert got == [(0x101, b"\x01\x02\x03", False), (0x102, bytes(range(48)), True)]


def test_inverted_filter_drops_one_id_and_forwards_the_rest(
    vcan_channel, vcan_second_channel, cangw_rules, candump_capture
):
    cangw_rules.add("-s", vcan_second_channel, "-d", vcan_channel, "-e", "-f", "123~7FF")
    capture = candump_capture(vcan_channel)
    _send(
        vcan_second_channel,
        [
            can.Message(arbitration_id=frame_id, data=bytes([index]), is_extended_id=False)
            for index, frame_id in enumerate([0x122, 0x123, 0x124, 0x123, 0x125])
        ],
    )
    capture.stop(expect=3)  # 0x125 comes last: once it is logged, nothing is in flight
    assert [(m.arbitration_id, m.data[0]) for m in capture.messages()] == [(0x122, 0), (0x124, 2), (0x125, 4)]


def _protected(counter: int, value: int) -> bytearray:
    data = bytearray(8)
    data[1] = counter & 0x0F
    data[2:4] = value.to_bytes(2, "big")
    data[4:8] = b"\x11\x22\x33\x44"
    e2e.p01.e2e_p01_protect(data, DATA_ID, data_id_mode=e2e.p01.E2E_P01_DATAID_BOTH, increment_counter=False)
    return data


@pytest.mark.parametrize(
    "modification, expected_value",
    [
        (
            ["-m", "AND:D:0.0.FFFF0000FFFFFFFF", "-m", "OR:D:0.0.0000BEEF00000000"],
            lambda value: 0xBEEF,
        ),  # set
        (["-m", "XOR:D:0.0.0000800100000000"], lambda value: value ^ 0x8001),  # flip bits
    ],
)
def test_modify_rule_recomputes_a_valid_p01_crc(
    vcan_channel, vcan_second_channel, cangw_rules, candump_capture, modification, expected_value
):
    start = _crc8(0x00, [DATA_ID & 0xFF, DATA_ID >> 8])
    crc_rule = f"1:7:0:{start:X}:0:" + "".join(f"{entry:02X}" for entry in TABLE)
    cangw_rules.add(
        "-s", vcan_second_channel, "-d", vcan_channel, "-e", "-f", "2A0:7FF", *modification, "-c", crc_rule
    )
    originals = [_protected(counter, 0x1000 + 37 * counter) for counter in range(15)]
    capture = candump_capture(vcan_channel)
    _send(
        vcan_second_channel,
        [can.Message(arbitration_id=0x2A0, data=data, is_extended_id=False) for data in originals],
    )
    capture.stop(expect=len(originals))
    received = [bytearray(m.data) for m in capture.messages()]
    assert len(received) == len(originals)
    for original, data in zip(originals, received):
        value = int.from_bytes(original[2:4], "big")
        assert int.from_bytes(data[2:4], "big") == expected_value(value) != value
        assert data[1] == original[1] and data[4:] == original[4:]  # counter and other bytes untouched
        assert data[0] != original[0]  # CRC recomputed ...
        assert e2e.p01.e2e_p01_check(data, DATA_ID, data_id_mode=e2e.p01.E2E_P01_DATAID_BOTH)  # ... and valid
        tampered_without_crc = bytearray(original)
        tampered_without_crc[2:4] = data[2:4]
        assert not e2e.p01.e2e_p01_check(
            tampered_without_crc, DATA_ID, data_id_mode=e2e.p01.E2E_P01_DATAID_BOTH
        )  # the check does bite
