"""`sbw-hil offline`'s can.log: the fast per-tick/per-ID line builder writes exactly `format_line`'s text."""

from pathlib import Path

from emulator.cli import main
from emulator.protocol.candump import format_line, parse_line

REPO = Path(__file__).resolve().parents[3]


def test_every_offline_log_line_is_what_format_line_writes(tmp_path):
    out = tmp_path / "run"
    args = ["offline", str(REPO / "scenarios/demo.toml"), "--out", str(out), "--quiet", "--no-figures"]
    assert main([*args, "--set", "duration_s=0.02"]) == 0
    lines = (out / "can.log").read_text(encoding="ascii").splitlines()
    assert len(lines) > 200
    for line in lines:
        frame = parse_line(line)
        expected = format_line(
            frame.timestamp_s,
            "offline",
            frame.frame_id,
            frame.data,
            is_fd=frame.is_fd,
            bitrate_switch=frame.is_fd,
        )
        assert line == expected
