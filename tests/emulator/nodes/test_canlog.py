"""Logs through python-can: the formats that keep CAN FD, the 100 ms flush, reading back."""

import time

import can
import pytest

from emulator.errors import UsageError
from emulator.nodes.canlog import FLUSH_PERIOD_S, LogFormatError, LogWriters, check_log_path, read_log

FD = can.Message(
    timestamp=1.7e9,
    arbitration_id=0x60,
    data=bytes(range(16)),
    is_fd=True,
    bitrate_switch=True,
    is_extended_id=False,
)
CLASSIC = can.Message(timestamp=1.7e9 + 1e-3, arbitration_id=0x0A0, data=bytes(5), is_extended_id=False)


@pytest.mark.parametrize("name", ["a.log", "a.asc", "a.blf", "a.mf4"])
def test_every_accepted_format_gives_back_the_frames_whole(tmp_path, name):
    logs = LogWriters([tmp_path / name], "vcan0")
    logs.write(FD)
    logs.write(CLASSIC)
    logs.stop()
    back = [(f.frame_id, f.data, f.is_fd, f.bitrate_switch) for f in read_log(tmp_path / name)]
    assert back == [(0x60, bytes(range(16)), True, True), (0x0A0, bytes(5), False, False)]


@pytest.mark.parametrize("name", ["a.csv", "a.trc", "a.db", "a.txt", "a"])
def test_a_format_that_loses_can_fd_is_refused(name):
    with pytest.raises(LogFormatError, match="CAN FD"):
        check_log_path(name)


def test_the_candump_log_line_and_the_live_flush(tmp_path):
    """The run's can.log: exactly candump -L (no direction flag), pushed to the file every 100 ms."""
    logs = LogWriters([], "vcan0", candump_log=tmp_path / "can.log")
    logs.write(FD)
    time.sleep(FLUSH_PERIOD_S + 0.02)
    logs.write(CLASSIC)  # the first write after the flush period pushes both to the file
    text = (tmp_path / "can.log").read_text()
    logs.stop()
    assert text.splitlines() == [
        "(1700000000.000000) vcan0 060##1" + bytes(range(16)).hex().upper(),
        "(1700000000.001000) vcan0 0A0#0000000000",
    ]


def test_a_frame_with_no_candump_line_is_refused_before_any_log_gets_it(tmp_path):
    from emulator.protocol.candump import CandumpFormatError

    logs = LogWriters([tmp_path / "extra.asc"], "vcan0", candump_log=tmp_path / "can.log")
    with pytest.raises(CandumpFormatError):
        logs.write(can.Message(timestamp=1.7e9, arbitration_id=0x800, is_extended_id=False, data=b"\x01"))
    logs.write(CLASSIC)
    logs.stop()
    assert [f.frame_id for f in read_log(tmp_path / "extra.asc")] == [0x0A0]
    assert (tmp_path / "can.log").read_text() == "(1700000000.001000) vcan0 0A0#0000000000\n"


def test_a_cut_off_log_is_one_usage_error(tmp_path):
    path = tmp_path / "can.log"
    path.write_text("(1700000000.000000) vcan0 0A0#0000000000\n(1700000000.0010")
    with pytest.raises(UsageError, match="cannot read log"):
        list(read_log(path))
    with pytest.raises(UsageError, match="no log file"):
        list(read_log(tmp_path / "missing.log"))


STRICT_LINES = [
    b"(1700000000.000000) offline 0A0#0000000000\n",
    b"(1700000000.001000) offline 060##1000102030405060708090A0B0C0D0E0F\n",
    b"(1700000000.002000) 01 1FFFFFFF#\n",  # an extended ID, no data, a numeric channel ("01" -> "1")
    b"(1700000000.003000) vcan0 123##0AB\n",
]


def test_the_strict_scan_counts_what_python_can_reads(tmp_path):
    """count_strict_candump: the same (channel, ID) counts as python-can's reader for a file of strict
    lines, so the after-run check and the report may skip python-can's per-line parse."""
    from collections import Counter

    from emulator.nodes.canlog import count_strict_candump

    path = tmp_path / "can.log"
    path.write_bytes(b"".join(STRICT_LINES * 3))
    expected = Counter((f.channel, f.frame_id) for f in read_log(path))
    assert count_strict_candump(path) == expected
    assert expected[("1", 0x1FFFFFFF)] == 3


def test_the_strict_scan_reads_lines_across_its_blocks(tmp_path, monkeypatch):
    """count_strict_candump reads the file in blocks: a line cut by a block's end is read whole, and a bad
    line in a later block is still found."""
    from collections import Counter

    from emulator.nodes import canlog

    monkeypatch.setattr(canlog, "_READ_BLOCK_BYTES", 7)  # shorter than any line
    path = tmp_path / "can.log"
    path.write_bytes(b"".join(STRICT_LINES * 2))
    assert canlog.count_strict_candump(path) == Counter((f.channel, f.frame_id) for f in read_log(path))
    path.write_bytes(b"".join(STRICT_LINES * 2) + b"(1700000000.000000) offline 0A0#000\n")
    assert canlog.count_strict_candump(path) is None


@pytest.mark.parametrize(
    "line",
    [
        b"(1700000000.000000) offline 0A0#R\n",  # a remote frame: python-can decides
        b"(1700000000.000000) offline 0a0#00\n",  # lower-case hex
        b"(1700000000.000000) offline 0A0#000\n",  # half a byte
        b"(1700000000.000000) offline 20000000#00\n",  # the error flag
        b"(1700000000.000000) offline 0A0#00 R\n",  # python-can's direction flag
        b"# a comment\n",
        b"\n",
        b"(1700000000.000000) offline 0A0#00",  # a cut last line
    ],
)
def test_any_other_line_leaves_the_verdict_to_python_can(tmp_path, line):
    from emulator.nodes.canlog import count_strict_candump
    from emulator.outcome import can_log_problems

    path = tmp_path / "can.log"
    path.write_bytes(STRICT_LINES[0] + line)
    assert count_strict_candump(path) is None
    if line.strip() in (b"", b"# a comment"):
        assert "lines are not candump -L frames" in can_log_problems(path)[0]
