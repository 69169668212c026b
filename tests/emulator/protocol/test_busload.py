"""Bits on the wire, bus load of the schedule, the `sbw-hil dbc` command, candump lines and `cantools decode`."""

import subprocess
import sys
from pathlib import Path

import pytest

from emulator.cli import main
from emulator.protocol import BusConfig, bus_load, classical_frame_bits, fd_frame_bits
from emulator.protocol.candump import CandumpFormatError, format_line

REPO = Path(__file__).resolve().parents[3]
DBC_DIR = REPO / "dbc"


def test_classical_frame_bits_match_the_textbook():
    # Davis et al. 2007: an 8-byte standard frame takes at most 135 bits; 0 bytes: 34 + 13 + 8 stuff bits
    assert classical_frame_bits(8) == 135
    assert classical_frame_bits(0) == 34 + 13 + 8
    assert classical_frame_bits(8, extended=True) == 54 + 64 + 13 + (54 + 64 - 1) // 4
    with pytest.raises(ValueError):
        classical_frame_bits(9)


def test_fd_frame_bits_by_hand():
    # 16 bytes, 11-bit ID: nominal 17 + 4 stuff + 13 tail = 34; data 5 + 128 + (149//4 - 4 = 33) + 4 + 17 + 6
    assert fd_frame_bits(16) == (34, 5 + 128 + 33 + 4 + 17 + 6)
    # 64 bytes: CRC-21 with 7 fixed stuff bits
    assert fd_frame_bits(64) == (34, 5 + 512 + ((21 + 512) // 4 - 4) + 4 + 21 + 7)
    # 10 bytes travel as 12 (DLC 9)
    assert fd_frame_bits(10) == fd_frame_bits(12)


def test_bus_load_and_default_configuration(proto):
    fd_1m_5m = BusConfig(1_000_000, 5_000_000)
    control = [m for m in proto.schedule() if m.segment == "control"]
    io = [m for m in proto.schedule() if m.segment == "io"]
    # a hand check of one message: PLANT_Vehicle, 8-byte classical at 1 kHz on a 1 Mbit/s bus = 13.5 %
    vehicle = next(m for m in io if m.name == "PLANT_Vehicle")
    assert vehicle.load(fd_1m_5m) == pytest.approx(135e-6 / 1e-3)
    assert bus_load(control, fd_1m_5m) < 0.5 and bus_load(io, fd_1m_5m) < 0.5
    assert bus_load(proto.schedule(), fd_1m_5m) > 0.5  # why the io segment exists
    with pytest.raises(ValueError):
        bus_load(control, BusConfig(1_000_000, None))  # classical bus, FD frames


def test_dbc_command_default_fits_and_single_bus_does_not(capsys):
    assert main(["dbc"]) == 0
    out = capsys.readouterr().out
    for name in ("SUP_MotorCmd", "PLANT_M1_Sense", "ECU2_Status", "FI_GateFault"):
        assert name in out
    assert "CAN FD 1M/5M on vcan0" in out and "CAN FD 1M/5M on vcan1" in out and "CAN FD 500k/2M" in out
    assert main(["dbc", "--single-bus"]) == 1
    assert main(["dbc", "--fd-data-bitrate", "0"]) == 1  # a classical bus cannot carry the FD frames
    assert main(["dbc", "--bitrate", "500k", "--fd-data-bitrate", "2M"]) == 1
    assert main(["dbc", "--io-channel", "vcan7"]) == 0
    assert "on vcan7" in capsys.readouterr().out


def test_dbc_command_bad_input_exits_2(capsys):
    assert main(["dbc", "--bitrate", "fast"]) == 2
    assert main(["dbc", "--bitrate", "0"]) == 2
    assert main(["dbc", "--dbc-dir", "/nonexistent"]) == 2
    assert "error" in capsys.readouterr().err


def test_candump_lines_are_exact_and_python_can_reads_them_back(tmp_path):
    """candump -L lines with no direction flag; python-can's can.LogReader reads them back unchanged."""
    import can

    line = format_line(1700000000.123456, "vcan0", 0x123, bytes.fromhex("DEADBEEF"))
    assert line == "(1700000000.123456) vcan0 123#DEADBEEF"
    fd = format_line(1.5, "vcan1", 0x60, bytes(range(16)), is_fd=True)
    assert fd == "(1.500000) vcan1 060##1" + bytes(range(16)).hex().upper()
    ext = format_line(2.0, "can0", 0x1ABCDE, b"\x01")
    assert ext == "(2.000000) can0 001ABCDE#01"
    log = tmp_path / "x.log"
    log.write_text("\n".join([line, fd, ext]) + "\n", encoding="ascii")
    with can.LogReader(log) as reader:
        back = list(reader)
    assert [(m.arbitration_id, bytes(m.data), m.is_fd, m.channel) for m in back] == [
        (0x123, bytes.fromhex("DEADBEEF"), False, "vcan0"),
        (0x60, bytes(range(16)), True, "vcan1"),
        (0x1ABCDE, b"\x01", False, "can0"),
    ]
    assert back[1].bitrate_switch and not back[1].error_state_indicator and back[2].is_extended_id
    for frame_id, data, extended in ((0x800, b"", False), (0x20000000, b"", True), (0x123, bytes(9), False)):
        with pytest.raises(CandumpFormatError):
            format_line(0.0, "vcan0", frame_id, data, is_extended=extended)


def test_cantools_decode_reads_our_log_classical_and_fd(proto, tmp_path):
    """`cantools decode dbc/sbw.dbc < can.log` decodes every message, classical and CAN FD lines."""
    import can

    from emulator.nodes.canlog import LogWriters

    log = tmp_path / "can.log"
    writers = LogWriters([], "vcan0", candump_log=log)
    for k, name in enumerate(proto.names):
        codec = proto.codec(name)
        values = {s.name: (s.minimum if s.minimum > 0 else 0) for s in codec.signals}
        e2e = proto.spec(name).e2e
        if e2e:
            values = {k2: v for k2, v in values.items() if k2 not in (e2e.crc_signal, e2e.counter_signal)}
        data = proto.sender(name).encode(values)
        writers.write(
            can.Message(
                timestamp=1700000000 + k * 1e-3,
                arbitration_id=proto.frame_id(name),
                is_extended_id=False,
                data=data,
                is_fd=proto.is_fd(name),
                bitrate_switch=proto.is_fd(name),
                channel="vcan0",
            )
        )
    writers.stop()
    lines = log.read_text().splitlines()
    assert all(line[-2:] not in (" R", " T") for line in lines)  # exactly candump -L: no direction flag
    cantools = [sys.executable, "-m", "cantools", "decode", str(DBC_DIR / "sbw.dbc")]
    result = subprocess.run(cantools, stdin=log.open(), capture_output=True, text=True, cwd=REPO, timeout=60)
    assert result.returncode == 0, result.stderr
    out = result.stdout
    decoded = [line for line in out.splitlines() if line.startswith("(")]
    assert len(decoded) == len(lines)  # one decoded line per frame
    assert "Unknown" not in out and "error" not in out.lower()
    for name in proto.names:
        assert f"::\n{name}(" in out, name  # every message decoded by name
