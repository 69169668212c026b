"""tick_lateness_us.csv: one row per tick, the command age in the row of its own tick.

The plant records a command age for every single-rate tick, None while a motor has had no duty frame yet
(the first tick or two). Before, those ticks were left out of the list, so that every age in the file sat
one or two rows above its tick: a held duty at tick 39 of a realtime run showed at tick 36-37."""

from __future__ import annotations

from pathlib import Path

from emulator.runner.records import write_lateness

DEMO = str(Path(__file__).resolve().parents[3] / "scenarios" / "demo.toml")


def test_each_command_age_is_written_in_its_own_ticks_row(tmp_path):
    path = write_lateness(tmp_path, [5.0, 4.0, 3.0, 2.0, 1.0], [None, None, 1, 2, 1])
    rows = [line.split(",") for line in path.read_text().splitlines()]
    assert rows[0] == ["tick", "lateness_us", "command_age_ticks"]
    assert rows[1:] == [["0", "5.000", ""], ["1", "4.000", ""], ["2", "3.000", "1"], ["3", "2.000", "2"],
                        ["4", "1.000", "1"]]  # fmt: skip


def test_the_plant_keeps_one_command_age_per_tick(tmp_path):
    import json

    from emulator import cli

    status = cli.main(["offline", DEMO, "--out", str(tmp_path / "run"), "--no-figures", "--quiet",
                       "--set", "duration_s=0.02", "--set", "ecu.current_loop_hz=1000"])  # fmt: skip
    assert status == 0
    plant = next(n for n in json.loads((tmp_path / "run" / "nodes.json").read_text()) if n["name"] == "plant")
    # every tick but the first (no duty frame yet) has an age, 1 offline: the summary is over those
    assert plant["command_age_ticks"] == {"min": 1, "mean": 1.0, "max": 1, "over_1": 0}
