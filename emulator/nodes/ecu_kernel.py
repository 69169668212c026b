"""The ECU's io sample and its duty frame in one compiled call: FOC, current law, SVPWM and the open-switch
detector (`controllers.io_kernel.ecu_io_sample`), then `ECUx_Duty`'s payload with its E2E P01 counter
and CRC (`emulator.protocol.frame_kernel.pack_frame`).

Why one call: encoding the duty frame in Python after the kernel returned (record codec, bytearray,
the E2E library's protect, the frame's tuple) cost 3.8 us per ECU and io period
(scripts/bench_io_period.py, demo, sade-stsmc); see `EcuLogic.io_step` for what this call saves. The
same code runs as plain Python when the kernels are not compiled (`controllers._jit`), with the same
bytes. Every duty frame the ECU sends is built here (also the single-rate bench's and the ones before
the first sample), so the frame has one encoder.
"""

from __future__ import annotations

import functools

import numpy as np

from controllers._jit import numba_decorator
from controllers.io_kernel import ecu_io_sample
from emulator.protocol import Protocol
from emulator.protocol.frame_kernel import frame_layout, pack_frame, value_slot

kernel = numba_decorator()

#: ECUx_Duty's value slots in its layout, in emulator.nodes.ecu.DUTY_FIELDS order
_GATE, _TICK, _DUTY_A, _DUTY_B, _DUTY_C = (value_slot(i) for i in range(5))


@kernel
def duty_frame(duty, out, gates_on, tick, da, db, dc, counter):
    """ECUx_Duty's payload into `out` (layout `duty`): gates on/off, Tick field `tick`, the three duties,
    alive counter `counter`. False: a value outside its raw range (`pack_frame`)."""
    duty[_GATE] = 1.0 if gates_on else 0.0
    duty[_TICK] = tick
    duty[_DUTY_A] = da
    duty[_DUTY_B] = db
    duty[_DUTY_C] = dc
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


def is_compiled() -> bool:
    return hasattr(ecu_io_exchange, "py_func")


class DutyFrameKernel:
    """One ECU's duty frame as the kernels build it: the message's layout array and payload buffer."""

    def __init__(self, proto: Protocol, name: str, fields: tuple[str, ...]) -> None:
        """`fields`: the values the ECU gives, in the order of the slots above (checked against the DBC)."""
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
        return tuple(self.layout[slot] for slot in (_GATE, _TICK, _DUTY_A, _DUTY_B, _DUTY_C))

    def pack(self, gates_on: bool, tick: int, da: float, db: float, dc: float, counter: int) -> bool:
        """`duty_frame` on this message's buffers."""
        return duty_frame(self.layout, self.out, gates_on, float(tick), da, db, dc, counter)

    def io_exchange_function(self, foc, detector):
        """``f(ia, ib, ic, theta_e, omega_e, iq_ref, vdc, gates_on, fresh, tick, counter) -> (code,
        packed)``: `ecu_io_exchange` on the FOC's and the detector's arrays (bound, not copied, as
        `FocCurrentControl.io_sample_function`) and this frame's buffers. Floats, bools and ints only:
        the one signature, loaded from numba's cache here, on copies, not in the first io period (`pack`,
        for the frames before the first sample, loads at its first call: 30 ms of start-up less on the
        two-rate bench, which never calls it)."""
        arrays = (*foc.io_sample_arrays(detector), self.layout)
        if is_compiled():
            scratch = [array.copy() for array in arrays]
            ecu_io_exchange(
                *scratch, bytearray(len(self.out)), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, True, True, 0.0, 0
            )
            duty_frame(self.layout.copy(), bytearray(len(self.out)), True, 0.0, 0.5, 0.5, 0.5, 0)
        return functools.partial(ecu_io_exchange, *arrays, self.out)
