"""Small campaign files for the campaign tests (short runs of the paper's early-fault scenario, on the
single-rate bench: the campaign machinery does not depend on the current-loop rate, and the 20 kHz default
runs about 10x slower)."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]


def write_campaign(
    path: Path, grid: str, *, duration_s: float = 0.3, seeds: str = "[1]", extra: str = ""
) -> Path:
    path.write_text(
        f'base = "scenarios/paper/e3_fault_early.toml"\nseeds = {seeds}\n{extra}\n'
        f'[set]\nduration_s = {duration_s}\n"ecu.current_loop_hz" = 1000\n\n[grid]\n{grid}\n',
        encoding="utf-8",
    )
    return path


def read_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture
def small_campaign(tmp_path) -> Path:
    """4 runs: two current loops x two faulted switches, one seed."""
    return write_campaign(
        tmp_path / "small.toml", 'controller = ["pi", "sade-stsmc"]\n"faults.0.switch" = ["S1", "S3"]'
    )
