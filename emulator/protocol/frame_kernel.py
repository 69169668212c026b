"""One io frame's payload built inside a compiled kernel: the signals packed and, for a protected message,
the AUTOSAR E2E Profile 1 alive counter and CRC (data ID mode BOTH, the bench's).

Why: the ECU sends a duty frame every io period (20,000 a second per ECU at the default rate); its
FOC, current law and detector already run in one numba call (`controllers.io_kernel.ecu_io_sample`),
and encoding the frame in that same call (`emulator.nodes.ecu_kernel`) instead of through the record
codec, a bytearray and the E2E library's protect saves about 2 us per frame (scripts/bench_io_period.py,
see docs/design.md).

What a kernel needs of a message is one float array (`frame_layout`): the payload length, the data ID
and per signal given its place, scale, offset and DBC range, and a slot for its physical value, which
the caller writes before `pack_frame`. The values are encoded as `RecordCodec.encode_saturating`
encodes a float (a non-finite value -> 0.0, then clipped to the DBC range; round half to even: numba's
`round` is Python's), tested against it and against `e2e.p01.e2e_p01_protect` on random values.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from controllers._jit import numba_decorator
from emulator.protocol.e2e import COUNTER_MODULUS

kernel = numba_decorator()

# ---------------------------------------------------------------- the layout array
FL_LENGTH = 0  #: payload bytes
FL_DATA_ID = 1  #: E2E P01 data ID; -1: unprotected
FL_SIGNALS = 2  #: signals given (their entries follow the header)
FL_HEADER = 3
SIG_START = 0  #: start bit (little endian)
SIG_BITS = 1
SIG_SIGNED = 2  #: 1.0: two's complement
SIG_SCALE = 3
SIG_OFFSET = 4
SIG_MIN = 5  #: DBC range (physical)
SIG_MAX = 6
SIG_RAW_MIN = 7
SIG_RAW_MAX = 8
SIG_VALUE = 9  #: the physical value to encode (the caller's slot)
SIG_ENTRY = 10

#: CRC-8 SAE J1850 (polynomial 0x1D), the CRC of E2E Profile 1, by table
_CRC8_POLY = 0x1D


def _crc8_table() -> np.ndarray:
    table = np.zeros(256, dtype=np.int64)
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ _CRC8_POLY) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table[byte] = crc
    return table


_CRC8_TABLE = _crc8_table()


def frame_layout(length: int, data_id: int | None, signals: Sequence) -> list[float]:
    """The layout array of a message (plain floats; `kernel_array` makes the kernels' kind of it):
    `signals` are the `SignalLayout`s of the values a caller gives, in the order it writes their
    SIG_VALUE slots (a protected message's CRC and counter are not among them)."""
    out = [float(length), -1.0 if data_id is None else float(data_id), float(len(signals))]
    for s in signals:
        entry = [0.0] * SIG_ENTRY
        entry[SIG_START], entry[SIG_BITS], entry[SIG_SIGNED] = (
            float(s.start),
            float(s.length),
            float(s.signed),
        )
        entry[SIG_SCALE], entry[SIG_OFFSET] = float(s.scale), float(s.offset)
        entry[SIG_MIN], entry[SIG_MAX] = float(s.minimum), float(s.maximum)
        entry[SIG_RAW_MIN], entry[SIG_RAW_MAX] = float(s.raw_min), float(s.raw_max)
        out.extend(entry)
    return out


def value_slot(index: int) -> int:
    """Where the value of given signal number `index` goes in the layout array."""
    return FL_HEADER + SIG_ENTRY * index + SIG_VALUE


class FrameBuffers:
    """What the kernels need of one message at one node: its layout array (`frame_layout`; a float64
    array for compiled kernels, else a list of Python floats) and the payload buffer they write."""

    def __init__(self, proto, name: str, fields: tuple[str, ...], e2e_header: bool = False) -> None:
        """`fields`: the values the node gives or reads, in its slots' order (checked against the DBC: the
        record codec's fields, a protected message's CRC and counter left out; with `e2e_header`, every
        signal of the record, CRC and counter included: a receiver's layout for `unpack_in_sequence`)."""
        record = proto.record_codec(name)
        if (record.record_type._fields if e2e_header else record.fields) != fields:
            raise ValueError(f"{name}: expected the signals {fields} in this order in the DBC")
        by_name = {s.name: s for s in record.signals}
        values = frame_layout(record.length, proto.data_id(name), [by_name[f] for f in fields])
        self.name = name
        self.layout = np.array(values, dtype=np.float64) if is_compiled() else values
        #: the payload buffer `pack_frame` writes (bytes(out) is the frame's data)
        self.out = bytearray(record.length)

    def values(self) -> tuple:
        """The values in the slots (the last frame packed or unpacked), in the fields' order."""
        return tuple(self.layout[value_slot(i)] for i in range(int(self.layout[FL_SIGNALS])))


def is_compiled() -> bool:
    """Whether these kernels are numba's (else plain Python: `controllers._jit`)."""
    return hasattr(pack_frame, "py_func")


@kernel
def p01_crc(out, data_id):
    """The P01 CRC of payload `out` (byte 0, the CRC's own, left out), data ID mode BOTH: the ID's low
    then high byte, then bytes 1.. (start value 0x00, no final XOR: E2E_P01's chained Crc_CalculateCRC8
    calls come to that; tested against the E2E library)."""
    crc = int(_CRC8_TABLE[data_id & 0xFF])
    crc = int(_CRC8_TABLE[crc ^ ((data_id >> 8) & 0xFF)])
    for i in range(1, len(out)):
        crc = int(_CRC8_TABLE[crc ^ out[i]])
    return crc


@kernel
def pack_frame(layout, out, counter):
    """Encode the values in `layout`'s slots into `out` (a bytearray of the payload's length); a protected
    message gets alive counter `counter` (low nibble of byte 1) and its P01 CRC (byte 0). Returns False,
    with `out` undefined, when a raw value falls outside its signal's raw range (the record codec then
    names it: it raises)."""
    for i in range(len(out)):
        out[i] = 0
    for n in range(int(layout[FL_SIGNALS])):
        e = FL_HEADER + SIG_ENTRY * n
        v = layout[e + SIG_VALUE]
        lo = layout[e + SIG_MIN]
        hi = layout[e + SIG_MAX]
        if not (lo <= v <= hi):  # also false for NaN
            if -np.inf < v < np.inf:
                v = lo if v < lo else hi
            else:
                v = 0.0
            if not (lo <= v <= hi):
                return False
        raw = round((v - layout[e + SIG_OFFSET]) / layout[e + SIG_SCALE])
        if raw < layout[e + SIG_RAW_MIN] or raw > layout[e + SIG_RAW_MAX]:
            return False
        bits = int(layout[e + SIG_BITS])
        start = int(layout[e + SIG_START])
        word = (raw & ((1 << bits) - 1)) << (start % 8)
        b = start // 8
        while word:
            out[b] |= word & 0xFF
            word >>= 8
            b += 1
    data_id = int(layout[FL_DATA_ID])
    if data_id >= 0:
        out[1] |= counter & 0x0F
        out[0] = p01_crc(out, data_id)
    return True


@kernel
def unpack_frame(layout, data):
    """Decode payload `data` into `layout`'s value slots as the record codec decodes (raw * scale, plus the
    offset when it has one; an identity signal's raw integer as a float), for a layout that holds every
    signal of its message (an unprotected one). Returns True when every value is within its DBC range
    (`RecordCodec.in_range`)."""
    in_range = True
    for n in range(int(layout[FL_SIGNALS])):
        e = FL_HEADER + SIG_ENTRY * n
        bits = int(layout[e + SIG_BITS])
        start = int(layout[e + SIG_START])
        shift = start % 8
        first = start // 8
        word = 0
        for i in range((shift + bits + 7) // 8):
            word |= data[first + i] << (8 * i)
        raw = (word >> shift) & ((1 << bits) - 1)
        if layout[e + SIG_SIGNED] != 0.0 and raw > layout[e + SIG_RAW_MAX]:
            raw -= 1 << bits
        scale = layout[e + SIG_SCALE]
        offset = layout[e + SIG_OFFSET]
        if scale == 1.0 and offset == 0.0:
            v = float(raw)
        elif offset == 0.0:
            v = raw * scale
        else:
            v = raw * scale + offset
        layout[e + SIG_VALUE] = v
        if not (layout[e + SIG_MIN] <= v <= layout[e + SIG_MAX]):
            in_range = False
    return in_range


@kernel
def unpack_in_sequence(layout, data, last_counter):
    """`unpack_frame` of a protected message's payload `data` whose P01 CRC the caller found good, when its
    alive counter follows `last_counter` (what `P01Checker.check` finds OK; the counter's own DBC range,
    0..14, is checked with the other values when `layout` holds every signal, CRC and counter included).
    Returns True when the payload has the layout's length, is in sequence and every value is in range
    (`Receiver.receive_values`' steady case); False: the caller takes the receiver's general path."""
    if len(data) != int(layout[FL_LENGTH]):
        return False
    delta = (data[1] & 0x0F) - last_counter
    if delta != 1 and delta != 1 - COUNTER_MODULUS:
        return False
    return unpack_frame(layout, data)
