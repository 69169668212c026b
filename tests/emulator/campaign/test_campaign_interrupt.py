"""SIGTERM a campaign halfway, run it again into the same DIR: only the missing runs execute."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import psutil
import pytest

from emulator.campaign.store import RECORD_FILE
from emulator.cli import main
from tests.emulator.campaign.conftest import REPO, read_rows, write_campaign

pytestmark = pytest.mark.slow
N_RUNS = 12


def _finished(out) -> int:
    runs = out / "runs"
    return sum(1 for p in runs.iterdir() if (p / RECORD_FILE).exists()) if runs.is_dir() else 0


def test_sigterm_keeps_finished_rows_and_a_rerun_executes_only_the_missing(tmp_path, capsys):
    path = write_campaign(
        tmp_path / "c.toml",
        'controller = ["pi", "stsmc", "hinf", "sade-stsmc"]\n"faults.0.t" = [0.1, 0.15, 0.2]',
        duration_s=1.0,
    )
    out = tmp_path / "out"
    cmd = [
        sys.executable,
        "-m",
        "emulator",
        "campaign",
        str(path),
        "--out",
        str(out),
        "--workers",
        "1",
        "--quiet",
    ]
    proc = subprocess.Popen(cmd, cwd=REPO, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    while _finished(out) < N_RUNS // 2:
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
        assert time.monotonic() < deadline, "the campaign did not get halfway"
        time.sleep(0.02)
    children = psutil.Process(proc.pid).children(recursive=True)
    assert children, "the local cluster's worker processes"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert "stopped by SIGTERM" in err and len(err.strip().splitlines()) == 1, err
    gone, alive = psutil.wait_procs(children, timeout=30)
    assert not alive, f"worker processes left behind: {alive}"

    rows = read_rows(out / "results.csv")
    done = {r["run_id"] for r in rows if r["status"] == "done"}
    assert len(rows) == len(done) == _finished(out)
    assert N_RUNS // 2 <= len(done) < N_RUNS
    before = {rid: json.loads((out / "runs" / rid / RECORD_FILE).read_text())["started"] for rid in done}

    rerun_start = time.time()
    assert main(["campaign", str(path), "--out", str(out), "--workers", "1"]) == 0
    missing = N_RUNS - len(done)
    assert (
        f"{N_RUNS} runs: {len(done)} already done, {missing} executed (0 failed)" in capsys.readouterr().out
    )
    records = [
        json.loads((out / "runs" / r["run_id"] / RECORD_FILE).read_text())
        for r in read_rows(out / "results.csv")
    ]
    assert len(records) == N_RUNS and all(r["status"] == "done" for r in records)
    executed_now = [r for r in records if r["started"] >= rerun_start]
    assert len(executed_now) == missing  # the rerun executed exactly the missing runs
    assert {r["run_id"]: r["started"] for r in records if r["run_id"] in done} == before  # the rest untouched
