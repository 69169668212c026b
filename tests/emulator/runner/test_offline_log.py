"""`sbw-hil offline`'s can.log: the fast per-tick/per-ID line builder writes exactly `format_line`'s text."""

from pathlib import Path

import can

from emulator.cli import main
from emulator.protocol.candump import format_line

REPO = Path(__file__).resolve().parents[3]


def test_every_offline_log_line_is_what_format_line_writes(tmp_path):
    out = tmp_path / "run"
    args = ["offline", str(REPO / "scenarios/demo.toml"), "--out", str(out), "--quiet", "--no-figures"]
    assert main([*args, "--set", "duration_s=0.02"]) == 0
    lines = (out / "can.log").read_text(encoding="ascii").splitlines()
    assert len(lines) > 200
    with can.LogReader(out / "can.log") as reader:
        frames = list(reader)
    assert len(frames) == len(lines)
    for line, frame in zip(lines, frames):
        expected = format_line(
            frame.timestamp,
            "offline",
            frame.arbitration_id,
            bytes(frame.data),
            is_fd=frame.is_fd,
            bitrate_switch=frame.is_fd,
        )
        assert line == expected
