"""The ECU's io sample and its duty frame in one compiled call: FOC, current law, SVPWM and the open-switch
detector (`controllers.io_kernel.ecu_io_sample`), then `ECUx_Duty`'s payload with its E2E P01 counter
and CRC (`emulator.protocol.frame_kernel.pack_frame`); `ecu_io_frame_exchange` decodes the sense frame
first, in the same call (`unpack_frame`).

Why one call: encoding the duty frame in Python after the kernel returned (record codec, bytearray,
the E2E library's protect, the frame's tuple) cost 3.8 us per ECU and io period
(scripts/bench_io_period.py, demo, sade-stsmc); see `EcuLogic.io_step` for what this call saves. The
same code runs as plain Python when the kernels are not compiled (`controllers._jit`), with the same
bytes. Every duty frame the ECU sends is built here (also the single-rate bench's and the ones before
the first sample), so the frame has one encoder.
"""

from __future__ import annotations

import functools

from controllers._jit import numba_decorator
from controllers.io_kernel import ecu_io_sample
from emulator.nodes.io_slots import (
    DUTY_A,
    DUTY_B,
    DUTY_C,
    DUTY_GATE,
    DUTY_TICK,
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
from emulator.protocol.frame_kernel import FrameBuffers, is_compiled, pack_frame, unpack_frame

kernel = numba_decorator()


@kernel
def duty_frame(duty, out, gates_on, tick, da, db, dc, counter):
    """ECUx_Duty's payload into `out` (layout `duty`): gates on/off, Tick field `tick`, the three duties,
    alive counter `counter`. False: a value outside its raw range (`pack_frame`)."""
    duty[DUTY_GATE] = 1.0 if gates_on else 0.0
    duty[DUTY_TICK] = tick
    duty[DUTY_A] = da
    duty[DUTY_B] = db
    duty[DUTY_C] = dc
    return pack_frame(duty, out, counter)


@kernel
def ecu_io_exchange(
    fpar,
    fst,
    dpar,
    dst,
    win,
    duty,
    out,
    ia,
    ib,
    ic,
    theta_e,
    omega_e,
    iq_ref,
    vdc,
    gates_on,
    fresh,
    tick,
    counter,
):
    """`ecu_io_sample` on this sample, then its duty frame (`duty_frame`). Returns (fault code, packed):
    the code as `ecu_io_sample` gives it (-1: an input was not finite), packed as `duty_frame`."""
    da, db, dc, code = ecu_io_sample(
        fpar, fst, dpar, dst, win, ia, ib, ic, theta_e, omega_e, iq_ref, vdc, gates_on, fresh
    )
    return code, duty_frame(duty, out, gates_on, tick, da, db, dc, counter)


@kernel
def ecu_io_frame_exchange(
    fpar, fst, dpar, dst, win, duty, out, sense, data, pole_pairs, iq_ref, gates_on, tick, counter
):
    """The sense frame `data` decoded (`unpack_frame` into layout `sense`), then `ecu_io_exchange` on it
    (a fresh sample). Returns (in range, fault code, packed, and the sample's nine values in the record's
    order, the integer signals as integers); a frame with a value out of range changes nothing else
    (in range False, the rest zeros: the caller's receiver takes that frame its general way)."""
    if not unpack_frame(sense, data):
        return False, 0, False, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0
    ia = sense[SENSE_IA]
    ib = sense[SENSE_IB]
    ic = sense[SENSE_IC]
    theta_e = sense[SENSE_THETA_E]
    omega_m = sense[SENSE_OMEGA_M]
    vdc = sense[SENSE_VDC]
    code, packed = ecu_io_exchange(
        fpar,
        fst,
        dpar,
        dst,
        win,
        duty,
        out,
        ia,
        ib,
        ic,
        theta_e,
        omega_m * pole_pairs,
        iq_ref,
        vdc,
        gates_on,
        True,
        tick,
        counter,
    )
    return (
        True,
        code,
        packed,
        int(sense[SENSE_TICK]),
        ia,
        ib,
        ic,
        theta_e,
        omega_m,
        sense[SENSE_THETA_M],
        int(vdc),
        int(sense[SENSE_FAULT]),
    )


def pack_duty(
    duty: FrameBuffers, gates_on: bool, tick: int, da: float, db: float, dc: float, counter: int
) -> bool:
    """`duty_frame` on this message's buffers."""
    return duty_frame(duty.layout, duty.out, gates_on, float(tick), da, db, dc, counter)


def io_exchange_functions(foc, detector, duty: FrameBuffers, sense: FrameBuffers) -> tuple:
    """(``f(ia, ib, ic, theta_e, omega_e, iq_ref, vdc, gates_on, fresh, tick, counter) -> (code,
    packed)``, ``g(data, pole_pairs, iq_ref, gates_on, tick, counter) -> ecu_io_frame_exchange's
    tuple``): the two kernels on the FOC's and the detector's arrays (bound, not copied, as
    `FocCurrentControl.io_sample_function`) and the frames' buffers. Floats, bools, ints and bytes only:
    one signature each, loaded from numba's cache here, on copies, not in the first io period (`pack_duty`,
    for the frames before the first sample, loads at its first call: 30 ms of start-up less on the
    two-rate bench, which never calls it)."""
    arrays = (*foc.io_sample_arrays(detector), duty.layout)
    if is_compiled():
        scratch = [array.copy() for array in arrays]
        ecu_io_exchange(
            *scratch, bytearray(len(duty.out)), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, True, True, 0.0, 0
        )
        scratch = [array.copy() for array in arrays]
        ecu_io_frame_exchange(
            *scratch,
            bytearray(len(duty.out)),
            sense.layout.copy(),
            bytes(len(sense.out)),
            1.0,
            0.0,
            True,
            0.0,
            0,
        )
    return (
        functools.partial(ecu_io_exchange, *arrays, duty.out),
        functools.partial(ecu_io_frame_exchange, *arrays, duty.out, sense.layout),
    )
