"""Realtime: a node process runs the bench's code once before the handshake, so that tick 0 does not.

The first call of each compiled kernel in a process loads numba's cached machine code, and the first pass
through the node logics builds what they build lazily. In a realtime run that cost fell into tick 0: the
plant's tick 0 took 17.6 ms, ticks 1-22 were late by 17.6 down to 1 ms, the ECUs' commands arrived up to
23 ticks old, both gate drivers tripped at 80 A and the run of scenarios/realtime_60s.toml diverged
(scripts/bench_realtime.py at 6deaf48). `warm_up` runs the whole bench offline for a few ticks, in memory:
every logic a node process holds goes through its steady path once, with nothing written and no bus.
"""

from __future__ import annotations

import dataclasses
import time

from emulator.scenario import Scenario

#: ticks of the warm-up run: tick 0 has no inputs yet, ticks 1 and 2 take the steady path
WARM_UP_TICKS = 3


def warm_up(scenario: Scenario) -> float:
    """Run `scenario`'s bench offline for WARM_UP_TICKS ticks with no run directory (a throwaway copy of
    every logic: the caller's own logics are untouched); return the wall time it took, s."""
    from emulator.runner.offline import OfflineBench

    started = time.perf_counter()
    short = dataclasses.replace(scenario, duration_s=WARM_UP_TICKS * scenario.tick_s)
    OfflineBench(short, None).run()
    return time.perf_counter() - started
