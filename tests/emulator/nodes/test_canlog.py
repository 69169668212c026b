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
    logs = LogWriters([tmp_path / "can.log"], "vcan0")
    logs.write(FD)
    time.sleep(FLUSH_PERIOD_S + 0.02)
    logs.write(CLASSIC)  # the first write after the flush period pushes both to the file
    text = (tmp_path / "can.log").read_text()
    logs.stop()
    assert text.splitlines() == [
        "(1700000000.000000) vcan0 060##1" + bytes(range(16)).hex().upper() + " R",
        "(1700000000.001000) vcan0 0A0#0000000000 R",
    ]


def test_a_cut_off_log_is_one_usage_error(tmp_path):
    path = tmp_path / "can.log"
    path.write_text("(1700000000.000000) vcan0 0A0#0000000000 R\n(1700000000.0010")
    with pytest.raises(UsageError, match="cannot read log"):
        list(read_log(path))
    with pytest.raises(UsageError, match="no log file"):
        list(read_log(tmp_path / "missing.log"))
