"""Small helpers the node logics share for filling frames: saturation to the DBC range, tick fields.

A value outside a signal's DBC range saturates at the range end, as a real ADC or a real frame field
would; the fast codec then never sees an out-of-range value from a node.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from emulator.protocol import Protocol, truncate_tick


def clip(proto: Protocol, message: str, signal: str, value: float) -> float:
    lo, hi = proto.codec(message).bounds[signal]
    if not math.isfinite(value):
        return 0.0
    return lo if value < lo else hi if value > hi else value


def clip_all(proto: Protocol, message: str, values: Mapping[str, float]) -> dict[str, float]:
    """Every float value saturated to its signal's DBC range (non-finite -> 0); ints pass unchanged."""
    bounds = proto.codec(message).bounds
    out = {}
    for name, v in values.items():
        if isinstance(v, float):  # numpy float64 included
            lo, hi = bounds[name]
            v = float(lo if v < lo else hi if v > hi else v) if v == v and v not in (_INF, -_INF) else 0.0
        out[name] = v
    return out


_INF = math.inf


def tick_field(proto: Protocol, message: str, k: int) -> int:
    """The value of a message's Tick signal for bench tick k (16-bit fields wrap)."""
    bits = proto.spec(message).tick_bits or 32
    return int(k) if bits >= 32 else truncate_tick(k, bits)
