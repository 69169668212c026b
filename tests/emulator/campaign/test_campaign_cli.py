"""`sbw-hil campaign` in-process on a local Dask cluster: the table, the run directories, resume, --force,
a failed run as a row, bad input as one line with exit status 2."""

from __future__ import annotations

import json

import pytest

from emulator.campaign.store import RECORD_FILE
from emulator.cli import main
from tests.emulator.campaign.conftest import read_rows, write_campaign


def _offline_trace(capsys, run_dir, tmp_path):
    out = tmp_path / f"local-{run_dir.name}"
    assert (
        main(["offline", str(run_dir / "scenario.toml"), "--out", str(out), "--no-figures", "--quiet"]) == 0
    )
    return out


def test_campaign_writes_one_row_per_run_and_run_directories_equal_to_offline(
    small_campaign, tmp_path, capsys
):
    out = tmp_path / "out"
    assert main(["campaign", str(small_campaign), "--out", str(out), "--workers", "2"]) == 0
    assert "4 runs: 0 already done, 4 executed (0 failed)" in capsys.readouterr().out
    rows = read_rows(out / "results.csv")
    assert len(rows) == 4 and all(r["status"] == "done" and r["reason"] == "" for r in rows)
    header = list(rows[0])
    assert header[:6] == ["run_id", "status", "reason", "seed", "controller", "faults.0.switch"]
    assert "event2_faulty_settling_time" in header and "detection_supervisor_latency_s" in header
    assert [(r["controller"], r["faults.0.switch"]) for r in rows] == [
        ("pi", "S1"),
        ("pi", "S3"),
        ("sade-stsmc", "S1"),
        ("sade-stsmc", "S3"),
    ]
    for row in rows:
        run = out / "runs" / row["run_id"]
        metrics = json.loads((run / "metrics.json").read_text())
        assert float(row["event2_normal_peak_irms"]) == metrics["events"][1]["normal"]["peak_irms"]
        assert row["worker"].startswith("tcp://127.0.0.1:")
        local = _offline_trace(capsys, run, tmp_path)
        for name in ("trace.csv", "can.log"):
            assert (run / name).read_bytes() == (local / name).read_bytes(), name
    assert not list((out / "runs").glob(".incoming-*"))


def test_rerun_executes_nothing_and_force_executes_everything(small_campaign, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["campaign", str(small_campaign), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    before = (out / "results.csv").read_bytes()
    assert main(["campaign", str(small_campaign), "--out", str(out)]) == 0
    assert "4 runs: 4 already done, 0 executed" in capsys.readouterr().out
    assert (out / "results.csv").read_bytes() == before
    assert main(["campaign", str(small_campaign), "--out", str(out), "--force", "--workers", "1"]) == 0
    assert "4 runs: 0 already done, 4 executed" in capsys.readouterr().out


def test_a_failed_run_is_a_row_with_its_reason_and_runs_again_next_time(tmp_path, capsys):
    path = write_campaign(
        tmp_path / "c.toml",
        '"faults.0.kind" = ["gate_open", "frame_drop"]\n"faults.0.message" = ["NoSuchMessage"]',
        duration_s=0.2,
    )
    out = tmp_path / "out"
    assert main(["campaign", str(path), "--out", str(out), "--workers", "1"]) == 1
    captured = capsys.readouterr()
    assert "1 of 2 runs failed" in captured.err and len(captured.err.strip().splitlines()) == 1
    rows = {r["faults.0.kind"]: r for r in read_rows(out / "results.csv")}
    assert rows["gate_open"]["status"] == "done"
    assert rows["frame_drop"]["status"] == "failed"
    assert "NoSuchMessage" in rows["frame_drop"]["reason"] and "\n" not in rows["frame_drop"]["reason"]
    assert main(["campaign", str(path), "--out", str(out), "--workers", "1"]) == 1
    assert "2 runs: 1 already done, 1 executed (1 failed)" in capsys.readouterr().out


def test_parquet_beside_the_csv_when_pyarrow_is_there(small_campaign, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    out = tmp_path / "out"
    assert main(["campaign", str(small_campaign), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    table = pq.read_table(out / "results.parquet").to_pylist()
    rows = read_rows(out / "results.csv")
    assert [t["run_id"] for t in table] == [r["run_id"] for r in rows]
    assert [t["event2_faulty_peak_irms"] for t in table] == [
        float(r["event2_faulty_peak_irms"]) for r in rows
    ]


def test_keep_on_worker_ships_only_the_small_files(small_campaign, tmp_path):
    out, keep = tmp_path / "out", tmp_path / "on-worker"
    assert main(["campaign", str(small_campaign), "--out", str(out), "--workers", "1", "--quiet",
                 "--keep-on-worker", str(keep)]) == 0  # fmt: skip
    for row in read_rows(out / "results.csv"):
        shipped = {p.name for p in (out / "runs" / row["run_id"]).iterdir()}
        assert shipped == {"scenario.toml", "metrics.json", "nodes.json", "report.md", RECORD_FILE}
        assert (keep / row["run_id"] / "trace.csv").is_file() and row["files_on"].endswith(
            str(keep / row["run_id"])
        )


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--workers", "0"], "--workers must be >= 1"),
        (["--scheduler", "127.0.0.1:1"], "tcp://HOST:PORT"),
        (["--scheduler", "tcp://127.0.0.1:1", "--connect-timeout", "1"], "cannot reach the Dask scheduler"),
    ],
)
def test_bad_arguments_are_one_line_and_exit_2(small_campaign, tmp_path, capsys, argv, message):
    assert main(["campaign", str(small_campaign), "--out", str(tmp_path / "o"), *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_a_foreign_non_empty_directory_is_refused_without_force(small_campaign, tmp_path, capsys):
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / "notes.txt").write_text("mine")
    assert main(["campaign", str(small_campaign), "--out", str(tmp_path / "o")]) == 2
    assert "use --force" in capsys.readouterr().err
    assert (tmp_path / "o" / "notes.txt").read_text() == "mine"


@pytest.mark.slow
def test_lockstep_mode_runs_the_bench_on_a_virtual_bus_with_the_offline_trace(tmp_path, capsys):
    path = write_campaign(
        tmp_path / "c.toml", 'controller = ["pi", "hinf"]', duration_s=0.3, extra='mode = "lockstep"'
    )
    out = tmp_path / "out"
    assert main(["campaign", str(path), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    for row in read_rows(out / "results.csv"):
        run = out / "runs" / row["run_id"]
        nodes = {n["name"]: n for n in json.loads((run / "nodes.json").read_text())}
        assert nodes["plant"]["bus"].startswith(f"virtual:c-{row['run_id']}-") and row["mode"] == "lockstep"
        local = _offline_trace(capsys, run, tmp_path)
        assert (run / "trace.csv").read_bytes() == (local / "trace.csv").read_bytes()
