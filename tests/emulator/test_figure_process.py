"""The report's figure process: the PNGs the run's own process would draw, byte for byte; every failure an
error of the command (exit status 70, one line); it outlives a Ctrl-C and ends when its run does."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest

from emulator import figure_process
from emulator.report_figures import FIGURES, FigureData, write_figures
from emulator.run_dir import load_trace, read_scenario
from tests.cli import sbw

SHORT = ("scenarios/demo.toml", "--quiet", "--set", "duration_s=0.02")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("figure-process") / "run"
    done = sbw("offline", *SHORT, "--out", str(out))  # figures drawn in the figure process
    assert done.returncode == 0, done.stderr
    return out


def _data(run_dir) -> FigureData:
    return FigureData.of(load_trace(run_dir)[0], read_scenario(run_dir))


def test_the_figure_process_draws_the_bytes_this_process_would(run_dir, tmp_path):
    here = tmp_path / "here"
    here.mkdir()
    assert write_figures(here, _data(run_dir)) == list(FIGURES)
    for name in FIGURES:
        assert (run_dir / name).read_bytes() == (here / name).read_bytes(), name
    assert [f"![{name}]({name})" for name in FIGURES] == [
        line for line in (run_dir / "report.md").read_text().splitlines() if line.startswith("![")
    ]


def test_serial_and_forked_drawing_give_the_same_files(run_dir, tmp_path, monkeypatch):
    serial, forked = tmp_path / "serial", tmp_path / "forked"
    serial.mkdir()
    forked.mkdir()
    assert figure_process._draw(forked, _data(run_dir)) == list(FIGURES)
    monkeypatch.setattr(figure_process.os, "sched_getaffinity", lambda pid: {0})
    assert figure_process._draw(serial, _data(run_dir)) == list(FIGURES)
    for name in FIGURES:
        assert (serial / name).read_bytes() == (forked / name).read_bytes(), name


def test_a_figure_that_fails_fails_the_command(tmp_path):
    out = tmp_path / "run"
    (out / "mode.png").mkdir(parents=True)  # drawn by the process itself, not the forked helper
    (out / "iq_tracking.png").mkdir()  # drawn by the forked helper
    done = sbw("offline", *SHORT, "--out", str(out), "--force")
    assert done.returncode == 70
    last = done.stderr.strip().splitlines()[-1]  # after the warning about the demo's late events
    assert last.startswith("sbw-hil: internal error in 'offline': FigureError: ") and "mode.png" in last
    assert "Traceback" not in done.stderr


def test_a_forked_figure_that_fails_is_an_error(run_dir, tmp_path):
    (tmp_path / "motor_angle.png").mkdir()
    with pytest.raises(figure_process.FigureError, match="motor_angle.png"):
        figure_process._draw(tmp_path, _data(run_dir))


def test_a_figure_process_that_is_gone_is_an_error(run_dir, tmp_path):
    with figure_process.started(True) as process:
        assert process is not None
        process._proc.kill()
        process._proc.wait()
        with pytest.raises(figure_process.FigureError, match="gone|without a reply"):
            process.submit(tmp_path, _data(run_dir))
            process.result()


def _wait_until_it_ignores(pid: int, signals, timeout_s: float = 30.0) -> None:
    """Until the process has set up its signal dispositions (/proc/PID/status SigIgn)."""
    wanted = sum(1 << (int(s) - 1) for s in signals)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        status = Path(f"/proc/{pid}/status").read_text()
        ignored = int(next(line.split()[1] for line in status.splitlines() if line.startswith("SigIgn:")), 16)
        if ignored & wanted == wanted:
            return
        time.sleep(0.01)
    raise AssertionError(f"process {pid} never ignored {signals}")


def test_it_outlives_a_ctrl_c_or_sigterm_and_ends_with_its_run(run_dir, tmp_path):
    with figure_process.started(True) as process:
        assert process is not None
        _wait_until_it_ignores(process._proc.pid, (signal.SIGINT, signal.SIGTERM))
        process._proc.send_signal(signal.SIGINT)  # the terminal's Ctrl-C reaches the whole group
        process._proc.send_signal(signal.SIGTERM)  # and so does a signal to the group
        process.submit(tmp_path, _data(run_dir))
        assert process.result() == list(FIGURES)
    assert process._proc.returncode == 0
    with figure_process.started(True) as idle:  # never given figures: ends when its stdin closes
        assert idle is not None
    assert idle._proc.returncode == 0


def test_an_exception_in_the_run_kills_the_process():
    with pytest.raises(ZeroDivisionError), figure_process.started(True) as process:
        assert process is not None
        1 / 0  # noqa: B018
    assert process._proc.returncode == -signal.SIGKILL


def test_without_figures_there_is_no_process():
    with figure_process.started(False) as process:
        assert process is None


def test_a_lockstep_run_draws_the_offline_runs_figures(run_dir, tmp_path):
    out = tmp_path / "run"
    done = sbw("run", *SHORT, "--bus", "local", "--out", str(out))  # figures in its figure process too
    assert done.returncode == 0, done.stderr
    assert (out / "trace.csv").read_bytes() == (run_dir / "trace.csv").read_bytes()
    for name in FIGURES:
        assert (out / name).read_bytes() == (run_dir / name).read_bytes(), name
