"""A short run's own process takes the plain-Python kernels (no numba import) and writes the same files as
the compiled kernels; SBW_PHYSICS_JIT, kernels already imported, or a caller's process keep the choice."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from emulator import kernel_choice
from emulator.physics import kernels
from emulator.physics._jit import is_compiled
from emulator.scenario import load
from tests.cli import REPO, SINGLE_RATE, sbw

DEMO = str(REPO / "scenarios" / "demo.toml")


@pytest.mark.parametrize(
    ("overrides", "plain"),
    [
        (["duration_s=0.01"], True),  # 200 substeps: 0.03 s more, against numba's 0.35 s
        (["duration_s=0.05"], True),
        (["duration_s=0.5"], False),
        (["duration_s=0.05", "plant.model=switching"], False),  # 1.25 ms a substep in plain Python
        (["duration_s=0.005", "plant.model=switching"], True),
    ],
)
def test_plain_kernels_pay_for_short_runs_only(overrides, plain):
    assert kernel_choice.plain_kernels_pay(load(DEMO, overrides)) is plain


def test_the_choice_sets_the_switch_only_when_free_to(monkeypatch):
    short = load(DEMO, ["duration_s=0.01"])
    environ: dict[str, str] = {}
    monkeypatch.setattr(kernel_choice.os, "environ", environ)
    # this test process has its kernels compiled already: nothing left to choose
    assert kernel_choice.choose_for_run(short) is False and environ == {}
    monkeypatch.setattr(kernel_choice, "KERNEL_MODULES", ("emulator.no_such_kernels",))
    assert kernel_choice.choose_for_run(load(DEMO, ["duration_s=1.0"])) is False and environ == {}
    environ[kernel_choice.JIT_ENV] = "1"  # the user's word
    assert kernel_choice.choose_for_run(short) is False and environ == {kernel_choice.JIT_ENV: "1"}
    del environ[kernel_choice.JIT_ENV]
    assert kernel_choice.choose_for_run(short) is True and environ == {kernel_choice.JIT_ENV: "0"}


def _modules_imported_by_a_console_run(argv: list[str]) -> set[str]:
    """The modules a fresh `python -m emulator ARGV` process imports (`-X importtime`), SBW_PHYSICS_JIT unset
    (the command makes its own kernel choice); the run must succeed."""
    env = {k: v for k, v in os.environ.items() if k != kernel_choice.JIT_ENV}
    done = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "emulator", *argv],
        capture_output=True,
        text=True,
        env=env,
        cwd=REPO,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return {line.rsplit("|", 1)[-1].strip() for line in done.stderr.splitlines() if "|" in line}


@pytest.mark.skipif(not is_compiled(kernels), reason="numba absent: every process runs plain kernels")
def test_a_short_command_skips_numba_and_writes_the_compiled_runs_files(tmp_path):
    run_args = ["offline", DEMO, "--quiet", "--no-figures", "--set", "duration_s=0.01"]
    for rate in ((), SINGLE_RATE):
        fresh, here = tmp_path / f"fresh{len(rate)}", tmp_path / f"here{len(rate)}"
        imported = _modules_imported_by_a_console_run([*run_args, *rate, "--out", str(fresh)])
        assert "emulator.physics.kernels" in imported and "numba" not in imported
        before = dict(os.environ)
        assert sbw(*run_args, *rate, "--out", str(here)).returncode == 0  # compiled, in this process
        assert dict(os.environ) == before  # a caller's process: no process-wide choice
        for name in ("trace.csv", "can.log", "metrics.json"):
            assert (fresh / name).read_bytes() == (here / name).read_bytes(), name


@pytest.mark.skipif(not is_compiled(kernels), reason="numba absent: every process runs plain kernels")
@pytest.mark.parametrize("bus", ["local", "virtual"])
def test_a_short_lockstep_run_on_threads_skips_numba_too(tmp_path, bus):
    run_args = ["run", DEMO, "--bus", bus, "--quiet", "--no-figures", "--set", "duration_s=0.01"]
    fresh, here = tmp_path / "fresh", tmp_path / "here"
    assert "numba" not in _modules_imported_by_a_console_run([*run_args, "--out", str(fresh)])
    assert sbw(*run_args, "--out", str(here)).returncode == 0
    assert (fresh / "trace.csv").read_bytes() == (here / "trace.csv").read_bytes()
