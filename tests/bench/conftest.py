"""Shared bench runs for the bench tests (each run once per session: they take a few seconds each)."""

from __future__ import annotations

import json
import subprocess
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@dataclass
class Run:
    dir: Path
    returncode: int
    stderr: str

    def nodes(self) -> dict:
        return {n["name"]: n for n in json.loads((self.dir / "nodes.json").read_text())}

    def trace(self) -> dict:
        from emulator.metrics import read_trace

        return read_trace(self.dir / "trace.csv")

    def metrics(self) -> dict:
        return json.loads((self.dir / "metrics.json").read_text())


def sbw(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    """`sbw-hil ARGS` in this process (the nodes of a `virtual` run are threads anyway)."""
    from tests.cli import sbw as sbw_in_process

    return sbw_in_process(*args, cwd=cwd)


def run_cli(out: Path, command: str, scenario: str, *extra: str) -> Run:
    proc = sbw(command, str(REPO / scenario), "--out", str(out), "--no-figures", "--quiet", *extra)
    return Run(out, proc.returncode, proc.stderr)


@pytest.fixture(scope="session")
def runs_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("bench_runs")


@pytest.fixture(scope="session")
def demo_lockstep(runs_dir) -> Run:
    return run_cli(runs_dir / "demo_a", "run", "scenarios/demo.toml", "--bus", "virtual:test-demo-a")


@pytest.fixture(scope="session")
def demo_lockstep_again(runs_dir) -> Run:
    return run_cli(runs_dir / "demo_b", "run", "scenarios/demo.toml", "--bus", "virtual:test-demo-b")


@pytest.fixture(scope="session")
def demo_offline(runs_dir) -> Run:
    return run_cli(runs_dir / "demo_off", "offline", "scenarios/demo.toml")
