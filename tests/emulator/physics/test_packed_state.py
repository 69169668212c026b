"""The plant's float arrays packed into one array for `kernels.advance` (`plant._packed`, `kernels.PK_*`):
each is a view of the arena, the kernels' slot readers find it there (compiled and plain Python), and a
change of step length puts the new discretisation into its slots."""

import numpy as np
import pytest

from emulator.physics import kernels, mechanics
from emulator.physics._jit import reference_kernels
from emulator.physics.parameters import PlantParams
from emulator.physics.plant import Plant, _packed


def test_packed_copies_into_one_array_and_returns_views():
    arrays = [np.arange(4.0).reshape(2, 2), np.arange(3.0), np.arange(6.0).reshape(2, 3)]
    arena, layout, views = _packed(arrays)
    assert arena.tolist() == [0, 1, 2, 3, 0, 1, 2, 0, 1, 2, 3, 4, 5]
    assert layout.tolist() == [0, 2, 2, 4, 3, 0, 7, 2, 3]
    for array, view in zip(arrays, views):
        assert view.shape == array.shape and np.shares_memory(view, arena)
        np.testing.assert_array_equal(view, array)
    with pytest.raises(ValueError, match="float64"):
        _packed([np.zeros(2, dtype=np.int64)])


@pytest.mark.parametrize("k", [kernels, reference_kernels()], ids=["compiled", "python"])
def test_the_kernels_read_every_slot_of_the_plants_arena(k):
    plant = Plant(PlantParams(), kernels=k)
    slots = {
        k.PK_ELEC: plant._elec,
        k.PK_MECH: plant._mech,
        k.PK_VEH: plant._veh,
        k.PK_MOTOR: plant._motor,
        k.PK_INV: plant._inv,
        k.PK_TRIP: plant._trip,
        k.PK_BOUNDS: plant._bounds,
        k.PK_ACC: plant._acc,
        k.PK_MECHP: plant._mechp,
        k.PK_VEHP: plant._vehp,
    }
    for slot, array in slots.items():
        read = (k.packed_2d if array.ndim == 2 else k.packed_1d)(plant._arena, plant._arena_layout, slot)
        np.testing.assert_array_equal(read, array)
        assert np.shares_memory(array, plant._arena)


def test_a_new_step_length_puts_its_discretisation_into_the_arena():
    params = PlantParams()
    plant = Plant(params)
    A, B = mechanics.continuous_matrices(params.motor1, params.motor2, params.mechanics)
    for dt_s in (1e-3, 5e-5, 1e-3):
        plant.step((0.5, 0.5, 0.5), True, (0.5, 0.5, 0.5), True, 0.0, 0.0, dt_s)
        n_sub, h = plant._last_split
        Ad, Bd = mechanics.discretise(A, B, h)
        np.testing.assert_array_equal(plant._Ad, Ad)
        np.testing.assert_array_equal(plant._Bd, Bd)
