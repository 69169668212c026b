"""Where the io frames' values sit in their layout arrays (`emulator.protocol.frame_kernel.frame_layout`), in
the nodes' field orders: `PLANT_Mx_Sense` in `emulator.nodes.plant.SENSE_FIELDS` order, `ECUx_Duty` in
`emulator.nodes.ecu.DUTY_FIELDS` order (both checked against the DBC when a node is built). One place for
both kernels that read or write them (`plant_kernel`, `ecu_kernel`)."""

from __future__ import annotations

from emulator.protocol.frame_kernel import value_slot

#: PLANT_Mx_Sense: Tick, Ia, Ib, Ic, ThetaE, OmegaM, ThetaM, Vdc, DriverFault
(
    SENSE_TICK,
    SENSE_IA,
    SENSE_IB,
    SENSE_IC,
    SENSE_THETA_E,
    SENSE_OMEGA_M,
    SENSE_THETA_M,
    SENSE_VDC,
    SENSE_FAULT,
) = (value_slot(i) for i in range(9))
#: ECUx_Duty: GateEnable, Tick, DutyA, DutyB, DutyC
DUTY_GATE, DUTY_TICK, DUTY_A, DUTY_B, DUTY_C = (value_slot(i) for i in range(5))
#: ECUx_Duty as the plant receives it (every signal): CRC, Counter, GateEnable, Tick, DutyA, DutyB, DutyC
DUTY_RX_CRC, DUTY_RX_COUNTER, DUTY_RX_GATE, DUTY_RX_TICK, DUTY_RX_A, DUTY_RX_B, DUTY_RX_C = (
    value_slot(i) for i in range(7)
)
