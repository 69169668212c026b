"""Runs that never lie: the outcome of a run (complete or not) in metrics.json, report.md, exit status."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from emulator import cli
from emulator.metrics import read_trace
from tests.cli import SINGLE_RATE

REPO = Path(__file__).resolve().parents[3]
DEMO = str(REPO / "scenarios/demo.toml")
SHORT = ["--set", "duration_s=0.05", "--set", "load=[]", "--set", "faults=[]", "--no-figures", "--quiet"]


def _load(torque_nm: float) -> list[str]:
    return ["--set", f"load=[{{t=0.01, torque_nm={torque_nm}}}]"]


def _one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def _outcome(run_dir: Path) -> tuple[dict, str, list[dict]]:
    metrics = json.loads((run_dir / "metrics.json").read_text())
    report = (run_dir / "report.md").read_text()
    nodes = json.loads((run_dir / "nodes.json").read_text())
    return metrics, report, nodes


def test_a_complete_run_says_complete(tmp_path, capsys):
    assert cli.main(["offline", DEMO, "--out", str(tmp_path / "r"), *SHORT]) == 0
    metrics, report, _ = _outcome(tmp_path / "r")
    assert metrics["complete"] is True and "reason" not in metrics
    assert report.startswith("# Run report")
    assert capsys.readouterr().err == ""


def test_divergence_offline_is_an_incomplete_run_naming_tick_and_quantity(tmp_path, capsys):
    out = tmp_path / "r"
    assert cli.main(["offline", DEMO, "--out", str(out), *SHORT, *_load(1e300)]) == 1
    line = _one_line(capsys.readouterr().err)
    # at the 20 kHz default: the first io period of tick 10 (200) already leaves the bounds
    assert "plant diverged at tick 10 (io period 200): m1_omega_m" in line
    assert "not finite" in line or "beyond +-1000" in line
    metrics, report, nodes = _outcome(out)
    assert metrics["complete"] is False and "tick 10" in metrics["reason"] and "\n" not in metrics["reason"]
    assert report.splitlines()[0].startswith("INCOMPLETE: plant diverged at tick 10")
    assert {n["name"] for n in nodes} >= {"plant", "ecu1", "ecu2", "supervisor", "injector"}
    trace = read_trace(out / "trace.csv")
    assert len(trace["t"]) == 10 and all(np.isfinite(col).all() for col in trace.values())


def test_divergence_on_the_bus_ends_the_run_with_the_same_reason(tmp_path, capsys):
    out = tmp_path / "r"
    assert cli.main(["run", DEMO, "--bus", "virtual", "--out", str(out), *SHORT, *_load(1e300)]) == 1
    line = _one_line(capsys.readouterr().err)
    assert "plant diverged at tick 10" in line
    metrics, report, _ = _outcome(out)
    assert metrics["complete"] is False and report.startswith("INCOMPLETE")


def test_an_overload_trips_the_gate_drivers_and_the_supervisor_stops_safely(tmp_path, capsys):
    """60 N m per motor, twice the motors' 30 N m peak: the currents pass 80 A, both gate drivers trip,
    both ECUs report overcurrent, the supervisor goes to safe stop; the run itself completes. Single-rate:
    a current loop at the 1 kHz CAN rate overshoots past the 80 A trip; the 20 kHz default holds the
    phase currents below it (79.4 A peak in 0.05 s), so the same overload trips nothing there and the load
    back-drives the rack instead."""
    out = tmp_path / "r"
    args = ["run", DEMO, "--bus", "virtual", "--out", str(out), *SHORT, *_load(60), *SINGLE_RATE]
    assert cli.main(args) == 0
    metrics, report, nodes = _outcome(out)
    by = {n["name"]: n for n in nodes}
    trips = by["plant"]["overcurrent_trips"]
    assert {t["motor"] for t in trips} == {1, 2} and all(t["peak_phase_current_a"] > 80 for t in trips)
    for ecu in ("ecu1", "ecu2"):
        assert by[ecu]["fault_code"] == 11 and by[ecu]["fault_tick"] > trips[0]["tick"]
    assert by["supervisor"]["mode_changes"][-1]["mode"] == 3
    assert (
        "tripped on overcurrent" in report and "(overcurrent)" in report and "final mode: safe stop" in report
    )
    trace = read_trace(out / "trace.csv")
    assert trace["m1_oc_trip"][-1] == 1.0 and trace["mode"][-1] == 3


def test_at_the_default_rate_a_driver_trip_is_reported_by_the_ecu_and_the_supervisor_stops_safely(tmp_path):
    """The two-rate ECU reads the gate driver's fault line with every io sample: with the trip threshold at
    40 A (inverter.overcurrent_trip_a) the 60 N m overload trips both drivers at the 20 kHz default too, and
    both ECUs report overcurrent after the trip (an ECU that ignored the line never did), the supervisor goes
    to safe stop."""
    out = tmp_path / "r"
    low_trip = ["--set", "inverter.overcurrent_trip_a=40"]
    assert cli.main(["run", DEMO, "--bus", "virtual", "--out", str(out), *SHORT, *_load(60), *low_trip]) == 0
    _, _, nodes = _outcome(out)
    by = {n["name"]: n for n in nodes}
    trips = by["plant"]["overcurrent_trips"]
    assert {t["motor"] for t in trips} == {1, 2}
    for ecu in ("ecu1", "ecu2"):
        assert by[ecu]["fault_code"] == 11 and by[ecu]["fault_tick"] >= trips[0]["tick"]
    assert by["supervisor"]["mode_changes"][-1]["mode"] == 3


def test_an_absurd_load_ends_protected_and_incomplete_not_346_km_away(tmp_path, capsys):
    out = tmp_path / "r"
    assert cli.main(["offline", DEMO, "--out", str(out), *SHORT, *_load(1e9)]) == 1
    line = _one_line(capsys.readouterr().err)
    assert "plant diverged at tick 10 (io period 200): m1_omega_m" in line and "beyond +-1000" in line
    metrics, report, nodes = _outcome(out)
    # at the 20 kHz default the first io period under the load already leaves the speed bound, before any
    # phase current reaches the 80 A trip (at a 1 kHz loop the same step also tripped the drivers)
    assert report.startswith("INCOMPLETE: plant diverged at tick 10") and metrics["complete"] is False
    trace = read_trace(out / "trace.csv")
    assert np.abs(trace["rack_x"]).max() < 0.25


def test_out_naming_a_used_directory_is_refused_unless_force(tmp_path, capsys):
    out = tmp_path / "r"
    assert cli.main(["offline", DEMO, "--out", str(out), *SHORT]) == 0
    (out / "old_figure.png").write_bytes(b"x")
    (out / "notes.txt").write_text("mine")
    capsys.readouterr()
    assert cli.main(["offline", DEMO, "--out", str(out), *SHORT]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "not empty" in line and "--force" in line
    assert cli.main(["offline", DEMO, "--out", str(out), *SHORT, "--set", "duration_s=0.02", "--force"]) == 0
    assert len(read_trace(out / "trace.csv")["t"]) == 20  # the new run's rows only
    assert not (out / "old_figure.png").exists() and (out / "notes.txt").read_text() == "mine"
    (tmp_path / "file").write_text("")
    assert cli.main(["offline", DEMO, "--out", str(tmp_path / "file"), *SHORT]) == 2


def test_default_run_directory_is_sanitised_and_under_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    name = ["--set", "name=../../../elsewhere/x"]
    assert cli.main(["offline", DEMO, *SHORT, *name]) == 0
    assert cli.main(["offline", DEMO, *SHORT, *name]) == 0  # same second: a second directory
    made = sorted(p for p in (tmp_path / "runs").iterdir())
    assert len(made) == 2 and all(p.name.startswith("elsewhere_x-") for p in made)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs"]


def test_duration_above_max_duration_is_refused_naming_the_key(capsys):
    assert cli.main(["offline", DEMO, "--set", "duration_s=1e9"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert line.startswith("sbw-hil: error: --set: duration_s") and "bench.max_duration_s = 3600" in line


def test_events_after_the_end_are_warned_and_get_no_metrics(tmp_path, capsys):
    out = tmp_path / "r"
    late = ["--set", "faults=[{t=2.0, kind='gate_open', motor=1, switch='S1'}]"]
    assert cli.main(["offline", DEMO, "--out", str(out), *SHORT, *late]) == 0
    line = _one_line(capsys.readouterr().err)
    assert line.startswith("sbw-hil: warning:") and "faults[0] (gate_open) at t = 2 s" in line
    metrics, report, _ = _outcome(out)
    assert metrics["events"] == [] and metrics["events_after_end"] == ["gate_open motor 1 at 2 s"]
    assert "Events after the end of the run" in report


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--set", "motor1.R=-1"], "sbw-hil: error: --set: motor1.R must be"),
        (["--set", "motor2.J=0"], "sbw-hil: error: --set: motor2.J must be"),
        (["--set", "motor1.pole_pairs=inf"], "sbw-hil: error: --set: motor1.pole_pairs"),
        (["--set", "nosuchkey=1"], "sbw-hil: error: --set: unknown key 'nosuchkey'"),
        (["--set", "novalue"], "sbw-hil: error: --set expects KEY=VALUE"),
        (["--set", "motor1.R.x=1"], "sbw-hil: error: --set: motor1.R must be a number"),
    ],
)
def test_set_errors_blame_the_option_and_name_the_motor(args, expected, capsys):
    assert cli.main(["offline", DEMO, *args]) == 2
    assert _one_line(capsys.readouterr().err).startswith(expected)


def test_a_bad_file_is_blamed_on_the_file(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[motor1]\nR = -1\n")
    assert cli.main(["offline", str(bad), "--set", "duration_s=0.01"]) == 2
    assert _one_line(capsys.readouterr().err).startswith(f"sbw-hil: error: {bad}: motor1.R must be")
    for i, text in enumerate(["x = " + "[" * 600 + "]" * 600, "[" + ".".join(["a"] * 500) + "]\nx = 1"]):
        deep = tmp_path / f"deep{i}.toml"
        deep.write_text(text + "\n")
        assert cli.main(["offline", str(deep)]) == 2
        assert _one_line(capsys.readouterr().err) == f"sbw-hil: error: {deep}: nested too deeply"
    assert cli.main(["offline", DEMO, "--set", "x=" + "[" * 600 + "]" * 600]) == 2
    assert _one_line(capsys.readouterr().err) == "sbw-hil: error: --set: value nested too deeply"


def test_no_command_is_one_line_on_stderr(capsys):
    assert cli.main([]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "a command is required: run, node, offline" in _one_line(captured.err)


def test_control_characters_in_an_error_stay_on_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(r'"a\u001eb\u2028c" = 1' + "\n")  # TOML escapes: the key holds the characters
    assert cli.main(["offline", str(bad)]) == 2
    assert "unknown key 'a\\x1eb\\u2028c'" in _one_line(capsys.readouterr().err)


@pytest.mark.parametrize(
    "args",
    [
        ["--bitrate", "1e15", "--fd-data-bitrate", "1", "--limit", "nan"],
        ["--bitrate", "1e15"],
        ["--bitrate", "inf"],
        ["--bitrate", "1.5"],
        ["--fd-data-bitrate", "1"],
        ["--fd-data-bitrate", "20M"],
        ["--limit", "nan"],
        ["--limit", "0"],
        ["--io-bitrate", "5"],
    ],
)
def test_dbc_refuses_impossible_numbers(args, capsys):
    assert cli.main(["dbc", *args]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and _one_line(captured.err)


def test_the_last_resort_handler_prints_one_line(monkeypatch, capsys):
    from emulator.commands import dbc

    def broken(args):
        raise ZeroDivisionError("a bug\nover two lines")

    monkeypatch.setattr(dbc, "run", broken)
    monkeypatch.delenv("SBW_HIL_DEBUG", raising=False)
    assert cli.main(["dbc"]) == cli.EXIT_INTERNAL_ERROR
    line = _one_line(capsys.readouterr().err)
    assert "internal error in 'dbc': ZeroDivisionError: a bug over two lines" in line
    assert math.isfinite(cli.EXIT_INTERNAL_ERROR)


def test_a_bench_that_cannot_start_still_marks_its_directory(tmp_path, monkeypatch, capsys):
    """A handshake timeout or a node that does not start: exit 2 with one line, and the directory says
    INCOMPLETE with that reason (not a bare scenario.toml)."""
    from emulator.errors import UsageError
    from emulator.runner import threads

    def no_answer(*args, **kwargs):
        raise UsageError("no answer from ECU1_Hello within 120 s (is every node started on the same bus?)")

    monkeypatch.setattr(threads, "run_threads", no_answer)
    out = tmp_path / "r"
    assert cli.main(["run", DEMO, "--bus", "virtual", "--out", str(out), *SHORT]) == 2
    assert "no answer from ECU1_Hello" in _one_line(capsys.readouterr().err)
    metrics, report, nodes = _outcome(out)
    assert metrics["complete"] is False and "no answer from ECU1_Hello" in metrics["reason"]
    assert report.startswith("INCOMPLETE: no answer") and nodes == []
