"""Dotted scenario keys (`--set` and campaign grids): tables, arrays of tables by index, top-level keys, clear errors."""

from __future__ import annotations

import pytest

from emulator import scenario
from emulator.errors import UsageError
from emulator.scenario_keys import set_key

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
        ("faults.1.t", "index 1 is outside the scenario's 1 entries"),
        ("faults.first.t", "must be an index"),
        ("controller.x", "'controller' is a value"),
        ("motor1..R", "empty part"),
    ],
)
def test_bad_keys_name_the_problem(key, message):
    with pytest.raises(UsageError, match=message):
        set_key(RAW, key, 1)


E3 = "scenarios/paper/e3_fault_early.toml"


def test_set_reaches_an_array_entry_by_its_index():
    scen = scenario.load(E3, ["faults.0.t=0.12", "load.0.torque_nm=7.5", "ecu.pi_bandwidth_hz=40"])
    assert scen.faults[0].t_s == 0.12 and scen.load[0].torque_nm == 7.5 and scen.ecu.pi_bandwidth_hz == 40
    assert scenario.load(E3).faults[0].t_s == 0.15  # the file itself is untouched


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("faults.3.t=0.1", "index 3 is outside the scenario's 1 entries"),
        ("faults.x.t=0.1", "'x' must be an index into an array of 1 entries"),
        ("faults.0=1", "must be a table"),
        ("faults=[]", None),
    ],
)
def test_a_bad_set_key_is_one_clear_line(override, message):
    if message is None:  # an empty array is a valid value; indexing into it is not
        with pytest.raises(UsageError, match="outside the scenario's 0 entries"):
            scenario.load(E3, [override, "faults.0.t=0.1"])
        return
    with pytest.raises(UsageError) as err:
        scenario.load(E3, [override])
    text = str(err.value)
    assert message in text and text.startswith("--set") and "\n" not in text


def test_set_index_into_a_missing_array_says_so():
    with pytest.raises(UsageError, match="the scenario has no 'faults' entries to index"):
        scenario.load("scenarios/realtime_60s.toml", ["faults.0.t=0.1"])
