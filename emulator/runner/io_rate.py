"""The io rate a realtime two-rate run can hold on this machine, chosen at start from a short calibration.

In realtime the plant publishes io period j at its deadline t0 + j / current_loop_hz and never waits; when
one io period of the whole bench costs more wall time than the io period itself, every deadline is missed
and the run stretches (the io link then runs slower than asked, and the CAN ticks with it). So before a
realtime run with N > 1 io periods per tick, `sbw-hil run` times the bench's own logics (plant, both ECUs,
supervisor: the offline runner, no bus) over `CALIBRATION_TICKS` CAN ticks at the asked rate, and runs the
highest N' <= N with N' io periods' cost (times `BUS_OVERHEAD`) inside one CAN tick. The choice is one
line on stderr, and nodes.json (`io_link`) and report.md state the rate asked for, the one run and the
io rate measured in wall time, never only the one asked for.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from emulator.scenario import Scenario

CALIBRATION_TICKS = 10
#: wall time of an io period on a bus over that of the offline runner: 750 us / 390 us per io period at
#: 20 kHz on `local` vs offline (e3, PI, this 2-core machine: nodes.json realtime_factor of a lockstep run
#: against the offline run's wall), rounded up
BUS_OVERHEAD = 2.0


@dataclass(frozen=True)
class IoRateChoice:
    asked_hz: float
    chosen_hz: float
    cost_per_io_period_us: float  #: measured wall time of one io period of the bench's logics, offline

    @property
    def reduced(self) -> bool:
        return self.chosen_hz < self.asked_hz

    def as_dict(self) -> dict:
        return {
            "current_loop_hz_asked": self.asked_hz,
            "current_loop_hz_chosen": self.chosen_hz,
            "calibration_us_per_io_period": self.cost_per_io_period_us,
            "calibration_bus_overhead": BUS_OVERHEAD,
        }

    def line(self) -> str:
        return (
            f"sbw-hil: realtime: the io link runs at {self.chosen_hz:g} Hz (asked {self.asked_hz:g} Hz): one io "
            f"period of the bench costs {self.cost_per_io_period_us:.0f} us here (x{BUS_OVERHEAD:g} on a bus) "
            f"against {1e6 / self.asked_hz:.0f} us"
        )


def io_period_cost_s(scenario: Scenario) -> float:
    """Wall time (s) of one io period of the bench's logics at the scenario's rate: the second of two
    offline runs of CALIBRATION_TICKS ticks (the first warms caches and compiled kernels)."""
    from dataclasses import replace

    from emulator.runner.offline import OfflineBench

    short = replace(scenario, duration_s=CALIBRATION_TICKS * scenario.tick_s, faults=(), load=())
    walls = []
    for _ in range(2):
        bench = OfflineBench(short, None)
        t0 = time.perf_counter()
        bench.run()
        walls.append(time.perf_counter() - t0)
    return walls[-1] / (CALIBRATION_TICKS * scenario.io_per_tick)


def choose_io_rate(scenario: Scenario, cost_s: float | None = None) -> IoRateChoice:
    """The highest io rate (a whole number N' <= N of io periods per CAN tick) whose io periods fit into
    one CAN tick with the bus overhead; at least the CAN rate (N' = 1, the single-rate bench)."""
    asked_n = scenario.io_per_tick
    cost = io_period_cost_s(scenario) if cost_s is None else cost_s
    fit = math.floor(scenario.tick_s / (cost * BUS_OVERHEAD)) if cost > 0 else asked_n
    chosen_n = max(1, min(asked_n, fit))
    return IoRateChoice(asked_n / scenario.tick_s, chosen_n / scenario.tick_s, cost * 1e6)
