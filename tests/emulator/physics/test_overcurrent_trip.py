"""The gate driver's hardware overcurrent trip and the divergence bounds of the plant."""

from __future__ import annotations

import math

import pytest

from emulator.physics.parameters import DivergenceBounds, InverterParams, MotorParams, PlantParams
from emulator.physics.plant import Plant, PlantDiverged

MID = (0.5, 0.5, 0.5)
TICK_S = 1e-3


def _plant(**inverter) -> Plant:
    return Plant(PlantParams(inverter=InverterParams(**inverter)), seed=0)


def test_ratings_are_stated_and_consistent():
    inv, motor = InverterParams(), MotorParams()
    assert motor.rated_current_a == 40.0
    assert inv.overcurrent_trip_a <= inv.rated_current_a  # the power stage is protected at its rating
    assert inv.overcurrent_trip_a > motor.rated_current_a  # the motor's rated peaks never trip
    assert 0 < inv.overcurrent_trip_s < PlantParams().substep_s
    with pytest.raises(ValueError, match="inverter.overcurrent_trip_a"):
        InverterParams(overcurrent_trip_a=-1.0)


def test_current_above_the_limit_latches_all_gates_off_for_the_rest_of_the_run():
    plant = _plant()
    plant.set_state(iq_a=(120.0, 0.0))  # motor 1: 120 A amplitude, above 80 A in phases b and c
    plant.step(MID, True, MID, True, 0.0, 0.0, TICK_S)
    assert plant.overcurrent_trip(1) == pytest.approx(TICK_S)
    assert plant.overcurrent_trip(2) is None
    assert plant.peak_phase_current(1) > 80.0
    assert plant.trace_values()["m1_oc_trip"] == 1.0 and plant.trace_values()["m2_oc_trip"] == 0.0
    # latched: with the gates enabled and a duty that would drive current, motor 1 stays a rectifier
    for _ in range(20):
        plant.step((0.9, 0.1, 0.1), True, MID, True, 0.0, 0.0, TICK_S)
    assert max(abs(i) for i in plant.phase_currents(1)) < 1.0
    assert plant.overcurrent_trip(1) == pytest.approx(TICK_S)


def test_current_below_the_limit_or_shorter_than_the_deglitch_time_does_not_trip():
    plant = _plant()
    plant.set_state(iq_a=(70.0, -70.0))
    plant.step(MID, True, MID, True, 0.0, 0.0, TICK_S)
    assert plant.overcurrent_trip(1) is None and plant.overcurrent_trip(2) is None
    # a deglitch time longer than the pulse: 120 A decays below 80 A within 3 substeps, no trip at 0.5 ms
    slow = _plant(overcurrent_trip_s=5e-4)
    slow.set_state(iq_a=(120.0, 0.0))
    slow.step(MID, True, MID, True, 0.0, 0.0, TICK_S)
    assert slow.overcurrent_trip(1) is None


def test_a_non_finite_state_raises_naming_the_quantity_and_restores_the_state():
    plant = _plant()
    plant.step(MID, True, MID, True, 0.0, 0.0, TICK_S)
    t0 = plant.t_s
    with pytest.raises(PlantDiverged) as info:
        plant.step(MID, True, MID, True, 1e300, 1e300, TICK_S)
    assert info.value.quantity.startswith(("m1_", "m2_", "rack")) and "not finite" in str(info.value)
    assert plant.t_s == t0 and all(math.isfinite(v) for v in plant.currents(1))
    assert isinstance(info.value, FloatingPointError)  # old callers catching FloatingPointError still do


def test_a_state_beyond_the_bounds_raises_naming_the_bound():
    plant = Plant(PlantParams(bounds=DivergenceBounds(max_motor_speed_rad_s=50.0)), seed=0)
    with pytest.raises(PlantDiverged, match=r"m1_omega_m = .* \(beyond \+-50\)"):
        for _ in range(200):
            plant.step(MID, False, MID, False, -20.0, 0.0, TICK_S)
    far = Plant(PlantParams(), seed=0)
    far.set_state(motor_angle_rad=1000.0)  # rack at 1000 * r_p / G = 0.47 m
    with pytest.raises(PlantDiverged, match="rack_x"):
        far.step(MID, False, MID, False, 0.0, 0.0, TICK_S)
