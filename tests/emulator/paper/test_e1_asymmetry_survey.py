"""scripts/survey_e1_asymmetry.py: every family's grid makes the scenario it says (checked through the
campaign loader, as the script runs it), and the section's verdict and reason follow the cells."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from emulator.campaign import spec

REPO = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(REPO / "scripts"))

import survey_e1_asymmetry as survey  # noqa: E402


@pytest.mark.parametrize("family", survey.FAMILIES, ids=lambda f: f.name)
def test_each_family_sets_motor_1_and_leaves_motor_2_nominal(family):
    runs = spec.expand(spec.parse(survey.family_campaign(family, {"coupling": "none"}), REPO / "x.toml"))
    assert [r.part for r in runs] == [str(i) for i in range(len(family.grid))]
    nominal = spec.expand(spec.parse(survey.family_campaign(family, {}), REPO / "x.toml"))[
        0
    ].scenario  # motor 2 as is
    for run, value in zip(runs, family.grid):
        sc = run.scenario
        assert sc.coupling == "none"
        p = sc.plant
        assert p.motor2 == nominal.plant.motor2
        assert p.motor_sensors(2) == p.sensors
        if isinstance(family, survey.SensorGain):
            assert p.motor_sensors(1).current_gain == pytest.approx([1 + value / 100] * 3)
        elif isinstance(family, survey.SensorOffset):
            assert p.motor_sensors(1).current_offset_a == pytest.approx([value / 1000, 0.0, 0.0])
        elif isinstance(family, survey.GearStiffness):
            assert (p.mechanics.K_m1, p.mechanics.K_m2) == pytest.approx((200 * (1 + value / 100), 200.0))
        elif isinstance(family, survey.Backlash):
            assert (p.mechanics.backlash_m1_rad, p.mechanics.backlash_m2_rad) == (value, 0.0)
        elif isinstance(family, survey.KtTolerance):
            assert p.motor1.torque_constant_nm_per_a == pytest.approx(0.75 * (1 + value / 100))
        elif isinstance(family, survey.ElectricalMismatch):
            assert p.motor1 == p.motor2.scaled(value)
        elif isinstance(family, survey.SlowPiWithOneMotorLoaded):
            assert (sc.controller, sc.ecu.pi_bandwidth_hz) == ("pi", value)
            assert {(s.t_s, s.motor): s.torque_nm for s in sc.load}[(0.5, 1)] == pytest.approx(40.0)
        else:  # the load share: motor 1 carries `value` of both shafts' total, the total stays 20 / 40 N m
            steps = {(s.t_s, s.motor): s.torque_nm for s in sc.load}
            assert steps[(0.1, 1)] + steps[(0.1, 2)] == pytest.approx(20.0)
            assert steps[(0.5, 1)] + steps[(0.5, 2)] == pytest.approx(40.0)
            assert steps[(0.1, 1)] == pytest.approx(20.0 * value)


def _result(cells_by_family: list[list[list[float]]]) -> dict:
    families = []
    for fam, cells in zip(survey.FAMILIES, cells_by_family):
        points = [{"value": v, "current_a": c, "torque_nm": [0.0] * 4, "objective": 0.0}
                  for v, c in zip(fam.grid, cells)]  # fmt: skip
        families.append({"family": fam.name, "kind": type(fam).__name__, "unit": fam.unit, "source": fam.source, "points": points,
                         "best_value": fam.grid[0]})  # fmt: skip
    return {"current_loop_hz": 20000.0, "paper": survey.PAPER["none"], "families": families, "wall_s": 1.0,
            "commit": "abc"}  # fmt: skip


def test_every_family_has_one_kind_of_reason():
    kinds = survey.SENSOR_KINDS + survey.MECHANICAL_KINDS + survey.SLOW_LOOP_KINDS
    assert sorted(type(f).__name__ for f in survey.FAMILIES) == sorted(kinds)


def _quiet() -> list[list[list[float]]]:
    return [[[0.001] * 4 for _ in fam.grid] for fam in survey.FAMILIES]


def _index(kind: str) -> int:
    return [type(f).__name__ for f in survey.FAMILIES].index(kind)


def test_the_verdict_names_a_family_that_reaches_the_paper_and_only_then():
    text = survey.section(_result(_quiet()), "cmd")
    assert "No single asymmetry of any family reaches" in text
    assert "the current loops track it: at most 0.001 A here" in text
    near = _quiet()
    i = _index("Backlash")
    near[i][0] = [1.9, 0.033, -1.0, 0.14]  # within 20 % of (1.85, 0.03, -1.09, 0.15)
    text = survey.section(_result(near), "cmd")
    assert (
        f"Reached +-20 % on all four cells: {survey.FAMILIES[i].name} = {survey.FAMILIES[i].grid[0]:g}"
        in text
    )
    assert "they measure the ripple" in text  # 1.9 A from a mechanical family: not tracked


def test_a_sensor_family_alone_does_not_count_as_untracked():
    cells = _quiet()
    cells[_index("SensorGain")] = [[-0.2, 0.19, -0.2, 0.19] for _ in survey.FAMILIES[0].grid]
    assert "the current loops track it" in survey.section(_result(cells), "cmd")


def test_the_slow_loop_reason_follows_its_peaks():
    cells = _quiet()
    assert "nearly the same disturbance" in survey.section(_result(cells), "cmd")
    i = _index("SlowPiWithOneMotorLoaded")
    cells[i] = [[1.2, 0.002, -1.1, 0.0] for _ in survey.FAMILIES[i].grid]
    text = survey.section(_result(cells), "cmd")
    assert "peaks up to 1.20 A and steady cells up to 0.002 A" in text and "two parameters, not one" in text
    assert "the current loops track it" in text  # the slow loop is not a mechanical asymmetry
