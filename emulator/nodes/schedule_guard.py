"""Realtime: whether an ECU's current sample came on the bench's schedule, for its open-switch detector.

The detector compares each current sample with what the duties the ECU sent one sample earlier should have
made of the previous one. On a bench whose processes share a few CPUs, a realtime sample can come off
schedule: the plant was late and catches up (its ticks then follow each other faster than their period,
with the duties the ECUs had no time to answer held), or the ECU itself was late and answers several
samples at once or skips to the newest. The plant then applied other duties than the ECU assumes, and the
residual looks like an open switch: in 60 s runs of scripts/bench_realtime.py one stall of 5-10 ms made
an ECU diagnose open_S3 or open_S6 on healthy motors, the supervisor isolated both, and the rack ran to its
end. A real ECU samples its own shunts on its own PWM clock; that the bench's transport was late is no
evidence about the inverter.

`ScheduleGuard.trusted(index)` is called once per sample (realtime only: lockstep and offline run on
schedule by construction, and never call it). A sample is off schedule when its index does not follow the
previous one or when the wall time since the previous sample differs from the period by more than
`TOLERANCE` of it; that sample and the next `SETTLE_SAMPLES - 1` are not trusted (the detector's command
memory reaches that far back), and the detector skips them as it skips a held sample.
"""

from __future__ import annotations

import time
from collections.abc import Callable

#: a sample is off schedule when the wall time since the previous one is off the period by this fraction
TOLERANCE = 0.5
#: samples not trusted from an off-schedule one on (that one included)
SETTLE_SAMPLES = 3


class ScheduleGuard:
    """Realtime schedule check of one ECU's samples (module docstring); counts the samples not trusted."""

    def __init__(self, period_s: float, clock: Callable[[], float] = time.perf_counter) -> None:
        """`period_s`: the sample period (the tick, or the io period on the two-rate bench), s."""
        self.period_s = period_s
        self._clock = clock
        self._last: tuple[int, float] | None = None
        self._left = 0
        #: samples not trusted so far (nodes.json: `detector_untrusted_samples`)
        self.untrusted = 0

    def trusted(self, index: int) -> bool:
        """Whether sample `index`, taken now, may be judged by the detector."""
        now = self._clock()
        last, self._last = self._last, (index, now)
        if last is not None and (
            index != last[0] + 1 or abs(now - last[1] - self.period_s) > TOLERANCE * self.period_s
        ):
            self._left = SETTLE_SAMPLES
        if self._left:
            self._left -= 1
            self.untrusted += 1
            return False
        return True
