"""`sbw-hil report` on partial, cut or damaged run directories: says what is missing, never a traceback."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from emulator import cli

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def good_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("good") / "run"
    args = ["offline", str(REPO / "scenarios/demo.toml"), "--out", str(out), "--quiet", "--no-figures"]
    assert cli.main([*args, "--set", "duration_s=0.2", "--set", "faults=[]"]) == 0
    return out


@pytest.fixture
def run_copy(good_run, tmp_path) -> Path:
    out = tmp_path / "run"
    shutil.copytree(good_run, out)
    return out


def _report(run_dir: Path, capsys) -> tuple[int, str, str]:
    status = cli.main(["report", str(run_dir), "--no-figures"])
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) <= 1, err
    first = (run_dir / "report.md").read_text().splitlines()[0] if (run_dir / "report.md").exists() else ""
    return status, err, first


def test_a_complete_directory_reports_complete(run_copy, capsys):
    status, err, first = _report(run_copy, capsys)
    assert status == 0 and err == "" and first.startswith("# Run report")
    assert json.loads((run_copy / "metrics.json").read_text())["complete"] is True


def test_a_directory_left_by_sigterm_is_incomplete_with_what_is_missing(run_copy, capsys):
    """What a run killed at tick 70 of 200 left before this version: a short trace, no nodes.json, no
    metrics.json, can.log cut in the middle of a line."""
    lines = (run_copy / "trace.csv").read_text().splitlines(keepends=True)
    (run_copy / "trace.csv").write_text("".join(lines[:71]))
    (run_copy / "nodes.json").unlink()
    (run_copy / "metrics.json").unlink()
    log = (run_copy / "can.log").read_bytes()
    (run_copy / "can.log").write_bytes(log[: log.index(b"\n", len(log) // 3) + 6])  # inside a line
    status, err, first = _report(run_copy, capsys)
    assert status == 1 and err.startswith("sbw-hil: incomplete run:")
    assert first.startswith("INCOMPLETE:")
    for phrase in ("trace.csv has 70 of 200 rows", "nodes.json is missing", "can.log's last line is cut"):
        assert phrase in first
    metrics = json.loads((run_copy / "metrics.json").read_text())
    assert metrics["complete"] is False and "70 of 200" in metrics["reason"]
    assert "(run: 70 ticks, 0.070 s of data)" in (run_copy / "report.md").read_text()


def test_a_trace_cut_mid_row_is_read_up_to_the_last_whole_row(run_copy, capsys):
    text = (run_copy / "trace.csv").read_text()
    (run_copy / "trace.csv").write_text(text[: len(text) - 37])  # cut inside the last row
    status, _, first = _report(run_copy, capsys)
    assert status == 1 and "trace.csv's last row is cut" in first and "has 199 of 200 rows" in first


def test_random_bytes_in_can_log_are_reported(run_copy, capsys):
    with open(run_copy / "can.log", "ab") as fh:
        fh.write(bytes(range(256)) + b"\n(12.5) vcan0 12G#00\n")
    status, _, first = _report(run_copy, capsys)
    assert status == 1 and "lines are not candump -L frames" in first


@pytest.mark.parametrize(
    "damage",
    [
        lambda d: (d / "trace.csv").write_text(""),
        lambda d: (d / "trace.csv").unlink(),
        lambda d: (d / "trace.csv").write_bytes(b"\xff\xfe\x00garbage\n1,2\n"),
        lambda d: (d / "trace.csv").write_text("t,tick\n0.0,0\n"),
        lambda d: (d / "trace.csv").write_text((d / "trace.csv").read_text().replace("\n", "\nx,y\n", 5)),
        lambda d: (d / "nodes.json").write_text("{not json"),
        lambda d: (d / "nodes.json").write_text('[1, "x", {"name": "plant", "late_or_missing": [1]}]'),
        lambda d: (d / "metrics.json").write_text('{"complete": false, "reason": "killed by the user"}'),
        lambda d: (d / "can.log").unlink(),
    ],
)
def test_damaged_files_give_an_incomplete_report_not_a_traceback(run_copy, capsys, damage):
    damage(run_copy)
    status, err, first = _report(run_copy, capsys)
    assert status == 1 and first.startswith("INCOMPLETE:") and err.startswith("sbw-hil: incomplete run:")


@pytest.mark.parametrize(
    "text", ["", "not toml [", "name = 1\n", "name='x'\nduration_s = 1\ntick_s = -1\n", "\udcff"]
)
def test_an_unusable_scenario_toml_is_one_error_line(run_copy, capsys, text):
    (run_copy / "scenario.toml").write_text(text, errors="surrogateescape")
    status = cli.main(["report", str(run_copy)])
    err = capsys.readouterr().err
    assert status == 2 and err.startswith("sbw-hil: error:") and len(err.splitlines()) == 1


def test_not_a_directory(tmp_path, capsys):
    assert cli.main(["report", str(tmp_path / "nothing")]) == 2
    assert "is not a run directory" in capsys.readouterr().err
