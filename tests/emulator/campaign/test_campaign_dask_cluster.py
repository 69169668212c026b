"""A campaign through a real Dask cluster: `dask scheduler` and two `dask worker` processes on 127.0.0.1.

Both workers must run some of the 12 runs, and every run's trace.csv (and can.log) that came back over the
cluster must equal the same run done locally (`sbw-hil offline` of its scenario.toml) byte for byte."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from emulator.cli import main
from tests.emulator.campaign.conftest import REPO, read_rows, write_campaign

pytestmark = pytest.mark.slow
DASK = Path(sys.executable).with_name("dask")
START_TIMEOUT_S = 120


def _wait_for(predicate, what: str, procs: list[subprocess.Popen]) -> None:
    deadline = time.monotonic() + START_TIMEOUT_S
    while not predicate():
        dead = [p.args for p in procs if p.poll() is not None]
        if dead:
            raise AssertionError(f"{dead[0]} exited while waiting for {what}")
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.2)


@pytest.fixture
def loopback_cluster(tmp_path):
    """(scheduler address, [worker names]) of a scheduler and two one-thread workers bound to 127.0.0.1."""
    from distributed import Client

    procs: list[subprocess.Popen] = []
    log = (tmp_path / "dask.log").open("w")

    def start(*args: str) -> None:
        procs.append(subprocess.Popen([str(DASK), *args], cwd=REPO, stdout=log, stderr=subprocess.STDOUT,
                                      start_new_session=True))  # fmt: skip

    sched_file = tmp_path / "scheduler.json"
    start(
        "scheduler",
        "--host",
        "127.0.0.1",
        "--port",
        "0",
        "--no-dashboard",
        "--scheduler-file",
        str(sched_file),
    )
    try:
        _wait_for(sched_file.exists, "the scheduler file", procs)
        with Client(scheduler_file=str(sched_file), timeout=START_TIMEOUT_S) as client:
            address = client.scheduler.address
            for name in ("worker-a", "worker-b"):
                start("worker", address, "--host", "127.0.0.1", "--nthreads", "1", "--nworkers", "1",
                      "--name", name, "--no-dashboard")  # fmt: skip
            _wait_for(lambda: len(client.scheduler_info()["workers"]) == 2, "two workers", procs)
            workers = sorted(client.scheduler_info()["workers"])
        assert address.startswith("tcp://127.0.0.1:") and all(
            w.startswith("tcp://127.0.0.1:") for w in workers
        )
        yield address, workers
    finally:
        for proc in procs:  # only the processes this fixture started, each by its own group
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
        for proc in procs:
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        log.close()


def test_twelve_runs_on_two_real_workers_equal_local_runs(loopback_cluster, tmp_path, capsys):
    address, workers = loopback_cluster
    path = write_campaign(
        tmp_path / "twelve.toml",
        'controller = ["pi", "stsmc", "hinf", "sade-stsmc"]\n"faults.0.switch" = ["S1", "S3", "S5"]',
        duration_s=0.5,
    )
    out = tmp_path / "out"
    assert main(["campaign", str(path), "--out", str(out), "--scheduler", address]) == 0
    assert "12 runs: 0 already done, 12 executed (0 failed) on 2 worker(s)" in capsys.readouterr().out
    rows = read_rows(out / "results.csv")
    assert len(rows) == 12 and all(r["status"] == "done" for r in rows)
    assert {r["worker"] for r in rows} == set(workers)  # both workers executed runs
    pids = {r["pid"] for r in rows}
    assert len(pids) == 2 and str(os.getpid()) not in pids
    for row in rows:
        run = out / "runs" / row["run_id"]
        local = tmp_path / "local" / row["run_id"]
        argv = ["offline", str(run / "scenario.toml"), "--out", str(local), "--no-figures", "--quiet"]
        assert main(argv) == 0
        assert (run / "trace.csv").read_bytes() == (local / "trace.csv").read_bytes(), row["run_id"]
        assert (run / "can.log").read_bytes() == (local / "can.log").read_bytes(), row["run_id"]
