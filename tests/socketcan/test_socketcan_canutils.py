"""can-utils on a real vcan0: cansend -> candump -L, the log format parsed with python-can's reader.

CAN FD flags: this kernel (Debian 6.1) marks every CAN FD frame with CANFD_FDF (0x04) as well, so
`cansend vcan0 456##1...` is logged as `456##5...`; the flags digit is compared without that bit.
"""

import subprocess
import time

import can

CANFD_FDF = 0x04


def _without_fdf(frame_text: str) -> str:
    head, fd, rest = frame_text.partition("##")
    if not fd:
        return frame_text
    return f"{head}##{int(rest[0], 16) & ~CANFD_FDF:X}{rest[1:]}"


FRAMES = [  # (cansend argument, expected candump -L frame text)
    ("123#DEADBEEF", "123#DEADBEEF"),
    ("12345678#0102", "12345678#0102"),  # extended id: 8 hex digits
    ("7FF#R", "7FF#R"),  # remote frame
    ("456##1" + "A5" * 64, "456##1" + "A5" * 64),  # CAN FD, BRS, 64 bytes
    ("0F0##0" + "00112233445566778899AABB", "0F0##000112233445566778899AABB"),  # CAN FD 12 bytes, no BRS
]


def test_cansend_frames_appear_in_candump_log_exactly(vcan_channel, candump_capture):
    capture = candump_capture(vcan_channel)
    t_start = time.time()
    for argument, _ in FRAMES:
        subprocess.run(["cansend", vcan_channel, argument], check=True)
    t_end = time.time()
    lines = capture.stop(expect=len(FRAMES))
    logged = [line.split(" ") for line in lines]
    assert [(channel, _without_fdf(text)) for _, channel, text in logged] == [
        (vcan_channel, text) for _, text in FRAMES
    ]
    stamps = [float(line.split(" ")[0].strip("()")) for line in lines]
    assert stamps == sorted(stamps)
    assert t_start - 0.01 <= stamps[0] and stamps[-1] <= t_end + 0.01  # kernel receive times, 10 ms slack


def test_candump_log_parses_with_python_can_reader(vcan_channel, candump_capture):
    capture = candump_capture(vcan_channel)
    for argument, _ in FRAMES:
        subprocess.run(["cansend", vcan_channel, argument], check=True)
    capture.stop(expect=len(FRAMES))
    messages = capture.messages()
    assert [
        (m.arbitration_id, m.is_extended_id, m.is_remote_frame, m.is_fd, m.bitrate_switch) for m in messages
    ] == [
        (0x123, False, False, False, False),
        (0x12345678, True, False, False, False),
        (0x7FF, False, True, False, False),
        (0x456, False, False, True, True),
        (0x0F0, False, False, True, False),
    ]
    assert bytes(messages[0].data) == bytes.fromhex("DEADBEEF")
    assert bytes(messages[3].data) == b"\xa5" * 64
    assert all(m.channel == vcan_channel for m in messages)


def test_candump_counts_every_frame_of_a_burst(vcan_channel, candump_capture):
    """500 back-to-back frames from python-can (classical and FD alternating): none lost, order kept."""
    capture = candump_capture(vcan_channel)
    with can.Bus(interface="socketcan", channel=vcan_channel, fd=True) as bus:
        for index in range(500):
            fd = index % 2 == 1
            bus.send(
                can.Message(
                    arbitration_id=0x200 + index % 16,
                    data=index.to_bytes(2, "big") * (16 if fd else 4),
                    is_extended_id=False,
                    is_fd=fd,
                    bitrate_switch=fd,
                )
            )
    capture.stop(expect=500)
    messages = capture.messages()
    assert len(messages) == 500
    assert [int.from_bytes(bytes(m.data[:2]), "big") for m in messages] == list(range(500))
    assert [m.is_fd for m in messages] == [index % 2 == 1 for index in range(500)]
