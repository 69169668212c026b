"""The one place that states the common closed-loop current bandwidth target.

Every current law (PI, H-infinity, STSMC and SADE-STSMC) is designed for the same bandwidth so that a
comparison measures the laws, not the tuning.

Choice: the bench closes the current loop over the bus at the tick rate ``fs = 1/ts`` with a
one-sample computation delay and a zero-order hold, i.e. about ``1.5 ts`` of pure delay. The usual rule
for digital current control with that delay is a bandwidth of ``fs/20``: the delay then costs
``1.5 * 2*pi/20 = 27 deg`` of phase at the bandwidth, which leaves a 60 deg phase margin for a loop that
is otherwise first-order. Faster targets (fs/10) cost 54 deg of delay phase and make every law
oscillatory; slower ones waste the sample rate.
"""

from __future__ import annotations

import math

#: Sample times every law must support (s): 20 kHz down to 500 Hz.
TS_MIN_S = 5e-5
TS_MAX_S = 2e-3

#: Sample rate over closed-loop bandwidth (both in Hz).
SAMPLES_PER_BANDWIDTH = 20.0


def current_loop_bandwidth_rad_s(tick_s: float) -> float:
    """Closed-loop current bandwidth target (rad/s) for sample time ``tick_s`` (s): ``2*pi/(20*ts)``."""
    check_sample_time(tick_s)
    return 2.0 * math.pi / (SAMPLES_PER_BANDWIDTH * tick_s)


def check_sample_time(tick_s: float) -> None:
    """Raise ValueError unless ``TS_MIN_S <= tick_s <= TS_MAX_S`` (small relative tolerance)."""
    if not (math.isfinite(tick_s) and TS_MIN_S * (1 - 1e-9) <= tick_s <= TS_MAX_S * (1 + 1e-9)):
        raise ValueError(f"sample time {tick_s!r} s outside the supported [{TS_MIN_S}, {TS_MAX_S}] s")
