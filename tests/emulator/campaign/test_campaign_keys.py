"""Dotted grid keys: tables, arrays of tables by index, top-level keys, clear errors."""

from __future__ import annotations

import pytest

from emulator.campaign.keys import set_key
from emulator.errors import UsageError

RAW = {
    "controller": "pi",
    "motor1": {"R": 1.0},
    "faults": [{"t": 0.15, "kind": "gate_open", "motor": 1, "switches": ["S3"]}],
    "load": [{"t": 0.1, "torque_nm": 10.0}, {"t": 0.5, "torque_nm": 20.0}],
}


def test_top_level_table_and_new_table():
    assert set_key(RAW, "controller", "hinf")["controller"] == "hinf"
    assert set_key(RAW, "motor1.R", 0.75)["motor1"] == {"R": 0.75}
    assert set_key(RAW, "motor2.J", 2e-3)["motor2"] == {"J": 2e-3}
    assert RAW["controller"] == "pi" and RAW["motor1"]["R"] == 1.0  # the input is never changed


def test_array_entries_by_index_and_switch_replaces_switches():
    out = set_key(RAW, "faults.0.switch", "S5")
    assert out["faults"][0]["switch"] == "S5" and "switches" not in out["faults"][0]
    assert set_key(RAW, "faults.0.t", 0.3)["faults"][0]["t"] == 0.3
    assert set_key(RAW, "load.1.torque_nm", 5.0)["load"][1]["torque_nm"] == 5.0
    assert set_key(RAW, "load.-1.t", 0.6)["load"][1]["t"] == 0.6


@pytest.mark.parametrize(
    "key, message",
    [
        ("faults.1.t", "index 1 is outside the base scenario's 1 entries"),
        ("faults.first.t", "must be an index"),
        ("controller.x", "'controller' is a value"),
        ("motor1..R", "empty part"),
    ],
)
def test_bad_keys_name_the_problem(key, message):
    with pytest.raises(UsageError, match=message):
        set_key(RAW, key, 1)
