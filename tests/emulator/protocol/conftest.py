"""Shared fixtures of the protocol tests: the project's protocol, loaded once per session."""

from pathlib import Path

import pytest

from emulator.protocol import Protocol

REPO = Path(__file__).resolve().parents[3]
DBC_DIR = REPO / "dbc"


@pytest.fixture(scope="session")
def proto() -> Protocol:
    return Protocol.load(DBC_DIR)


@pytest.fixture(scope="session")
def dbc_paths() -> list[Path]:
    paths = sorted(DBC_DIR.glob("*.dbc"))
    assert paths, "dbc/ holds no DBC file"
    return paths
