"""The plant's sense frame in one compiled call: a motor's sensor sample (`emulator.physics.kernels.
motor_sense`: phase currents, sensor model) and its `PLANT_Mx_Sense` payload
(`emulator.protocol.frame_kernel.pack_frame`).

Why one call: encoding the frame in Python after the sample (the record codec, the gate driver's trip
state, the frame's tuple) cost about 2 us per motor and io period (scripts/bench_io_period.py, demo,
sade-stsmc); see `PlantLogic._sense_frames`. The same code runs as plain Python when the kernels are not
compiled, with the same bytes. Every sense frame the plant sends is built here.
"""

from __future__ import annotations

from controllers._jit import numba_decorator
from emulator.nodes.io_slots import (
    DUTY_RX_A,
    DUTY_RX_B,
    DUTY_RX_C,
    DUTY_RX_COUNTER,
    DUTY_RX_CRC,
    DUTY_RX_GATE,
    DUTY_RX_TICK,
    SENSE_FAULT,
    SENSE_IA,
    SENSE_IB,
    SENSE_IC,
    SENSE_OMEGA_M,
    SENSE_THETA_E,
    SENSE_THETA_M,
    SENSE_TICK,
    SENSE_VDC,
)
from emulator.physics.kernels import motor_sense
from emulator.protocol.frame_kernel import pack_frame, unpack_in_sequence

kernel = numba_decorator()


@kernel
def sense_frame(m, elec, mech, sensp, noisy, na, nb, nc, ns, layout, out, tick, vdc, fault):
    """`motor_sense` of motor m (0|1) and its sense frame into `out` (layout `layout`; Tick field `tick`,
    DC link `vdc` in V, DriverFault `fault`). Returns the sample (ia, ib, ic, theta_e, omega_m, theta_m)
    and whether it packed (`pack_frame`)."""
    ia, ib, ic, theta_e, omega_m, theta_m = motor_sense(m, elec, mech, sensp, noisy, na, nb, nc, ns)
    layout[SENSE_TICK] = tick
    layout[SENSE_IA] = ia
    layout[SENSE_IB] = ib
    layout[SENSE_IC] = ic
    layout[SENSE_THETA_E] = theta_e
    layout[SENSE_OMEGA_M] = omega_m
    layout[SENSE_THETA_M] = theta_m
    layout[SENSE_VDC] = vdc
    layout[SENSE_FAULT] = fault
    return ia, ib, ic, theta_e, omega_m, theta_m, pack_frame(layout, out, 0)


@kernel
def duty_values(layout, data, last_counter):
    """An `ECUx_Duty` payload `data` with a good CRC, decoded when it is in sequence after alive counter
    `last_counter` and in range (`unpack_in_sequence`; `layout`: every signal of the message). Returns
    (steady, then the record's seven values in DBC order, the integer signals as integers); not steady:
    the rest zeros, and the caller's receiver takes the frame its general way."""
    if not unpack_in_sequence(layout, data, last_counter):
        return False, 0, 0, 0, 0, 0.0, 0.0, 0.0
    return (
        True,
        int(layout[DUTY_RX_CRC]),
        int(layout[DUTY_RX_COUNTER]),
        int(layout[DUTY_RX_GATE]),
        int(layout[DUTY_RX_TICK]),
        layout[DUTY_RX_A],
        layout[DUTY_RX_B],
        layout[DUTY_RX_C],
    )
