"""`Plant.step` with a sums array: the averages added in the kernel, and the status bits it returns."""

from __future__ import annotations

import numpy as np

from emulator.physics import kernels
from emulator.physics.parameters import PlantParams
from emulator.physics.plant import Plant

MID = (0.5, 0.5, 0.5)
IO_S = 5e-5


def test_the_sums_equal_adding_each_steps_averages_and_a_good_step_returns_zero():
    summed, reference = Plant(PlantParams(), seed=0), Plant(PlantParams(), seed=0)
    sums, expected = summed.new_step_average_sums(), reference.new_step_average_sums()
    duties = [(0.6, 0.45, 0.4), (0.3, 0.55, 0.62), (0.51, 0.49, 0.5)]
    for n in range(30):
        d1, d2 = duties[n % 3], duties[(n + 1) % 3]
        assert summed.step(d1, True, d2, n % 5 != 0, 0.5, -0.2, IO_S, sums) == 0
        reference.step(d1, True, d2, n % 5 != 0, 0.5, -0.2, IO_S)
        reference.add_step_averages(expected)
    assert np.array_equal(sums, expected) and sums.any()  # bit for bit, and not trivially zero
    assert summed.currents(1) == reference.currents(1)


def test_a_tripping_driver_sets_its_motor_bits_only():
    plant = Plant(PlantParams(), seed=0)
    plant.set_state(iq_a=(0.0, 120.0))  # motor 2 above the 80 A trip in phases b and c
    status = plant.step(MID, True, MID, True, 0.0, 0.0, 1e-3, plant.new_step_average_sums())
    assert status == (kernels.S_TRIPPED_1 | kernels.S_OVER_LIMIT_1) << 1
    assert plant.overcurrent_trip(2) is not None and plant.overcurrent_trip(1) is None
