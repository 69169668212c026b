"""The plant's sense frame in one compiled call: a motor's sensor sample (`emulator.physics.kernels.
motor_sense`: phase currents, sensor model) and its `PLANT_Mx_Sense` payload
(`emulator.protocol.frame_kernel.pack_frame`).

Why one call: encoding the frame in Python after the sample (the record codec, the gate driver's trip
state, the frame's tuple) cost about 2 us per motor and io period (scripts/bench_io_period.py, demo,
sade-stsmc); see `PlantLogic._sense_frames`. The same code runs as plain Python when the kernels are not
compiled, with the same bytes. Every sense frame the plant sends is built here.
"""

from __future__ import annotations

import numpy as np

from controllers._jit import numba_decorator
from emulator.physics.kernels import motor_sense
from emulator.protocol import Protocol
from emulator.protocol.frame_kernel import frame_layout, pack_frame, value_slot

kernel = numba_decorator()

#: PLANT_Mx_Sense's value slots in its layout, in emulator.nodes.plant.SENSE_FIELDS order
_TICK, _IA, _IB, _IC, _THETA_E, _OMEGA_M, _THETA_M, _VDC, _FAULT = (value_slot(i) for i in range(9))


@kernel
def sense_frame(m, elec, mech, sensp, noisy, na, nb, nc, ns, layout, out, tick, vdc, fault):
    """`motor_sense` of motor m (0|1) and its sense frame into `out` (layout `layout`; Tick field `tick`,
    DC link `vdc` in V, DriverFault `fault`). Returns the sample (ia, ib, ic, theta_e, omega_m, theta_m)
    and whether it packed (`pack_frame`)."""
    ia, ib, ic, theta_e, omega_m, theta_m = motor_sense(m, elec, mech, sensp, noisy, na, nb, nc, ns)
    layout[_TICK] = tick
    layout[_IA] = ia
    layout[_IB] = ib
    layout[_IC] = ic
    layout[_THETA_E] = theta_e
    layout[_OMEGA_M] = omega_m
    layout[_THETA_M] = theta_m
    layout[_VDC] = vdc
    layout[_FAULT] = fault
    return ia, ib, ic, theta_e, omega_m, theta_m, pack_frame(layout, out, 0)


def is_compiled() -> bool:
    return hasattr(sense_frame, "py_func")


class SenseFrameKernel:
    """One motor's sense frame as the kernels build it: the message's layout array and payload buffer."""

    def __init__(self, proto: Protocol, name: str, fields: tuple[str, ...]) -> None:
        """`fields`: the values the plant gives, in the order of the slots above (checked against the DBC)."""
        record = proto.record_codec(name)
        if record.fields != fields:
            raise ValueError(f"{name}: expected the signals {fields} in this order in the DBC")
        by_name = {s.name: s for s in record.signals}
        values = frame_layout(record.length, proto.data_id(name), [by_name[f] for f in fields])
        self.layout = np.array(values, dtype=np.float64) if is_compiled() else values
        #: the payload buffer every kernel call writes (bytes(out) is the frame's data)
        self.out = bytearray(record.length)

    def values(self) -> tuple:
        """The values of the last frame packed, in the fields' order (for the record codec's error)."""
        return tuple(
            self.layout[slot] for slot in (_TICK, _IA, _IB, _IC, _THETA_E, _OMEGA_M, _THETA_M, _VDC, _FAULT)
        )
