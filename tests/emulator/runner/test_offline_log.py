"""`sbw-hil offline`'s can.log: the fast per-tick/per-ID line builder writes exactly `format_line`'s text."""

from pathlib import Path

import can
import pytest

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


def test_a_run_that_stops_inside_a_tick_keeps_every_frame_it_routed(tmp_path):
    """can.log lines are collected per CAN tick and written in one call: a run that stops inside a tick
    (here an error raised after tick 6's io periods, before its lines are written) still has every
    routed frame in can.log, in order, none cut."""
    from emulator import scenario as scenario_mod
    from emulator.runner.offline import OfflineBench

    scen = scenario_mod.load(REPO / "scenarios/demo.toml", ["duration_s=0.02", "ecu.current_loop_hz=20000"])
    bench = OfflineBench(scen, tmp_path)
    original = bench._run_io_periods

    def io_periods(k):
        original(k)
        if k == 6:
            raise RuntimeError("stop inside tick 6")

    bench._run_io_periods = io_periods  # type: ignore[method-assign]
    with pytest.raises(RuntimeError, match="tick 6"):
        bench.run()
    text = (tmp_path / "can.log").read_text(encoding="ascii")
    assert text.endswith("\n")
    with can.LogReader(tmp_path / "can.log") as reader:
        frames = list(reader)
    assert len(frames) == bench.frames
    duty_id = bench.proto.frame_id("ECU1_Duty")
    assert sum(f.arbitration_id == duty_id for f in frames) == 7 * 20  # ticks 0..6, 20 io periods each
