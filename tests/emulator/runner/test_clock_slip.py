"""The realtime plant clock after a stall of its host: it slips (the simulated time pauses) instead of running
the missed ticks back to back, and says so; with slipping off it catches up, every missed tick a miss.

A minimal plant logic on a python-can virtual bus, no other node: its `publish` of tick STALL_TICK sleeps
STALL_S of wall time, as a process whose vCPU the hypervisor took away. Asserted are counts that a loaded
machine cannot produce by accident: a catch-up after a 30 ms stall is about 30 misses in a row, a slip one
(with a margin for the odd late tick of a busy machine).
"""

from __future__ import annotations

import time

import can
import pytest

from emulator.nodes.base import NodeLogic
from emulator.protocol import Protocol
from emulator.runner.clock import PlantHost

TICK_S = 1e-3
N_TICKS = 80
STALL_TICK = 10
STALL_S = 0.03


class _StallingPlant(NodeLogic):
    name = "plant"
    inputs: dict = {}

    def __init__(self, proto: Protocol) -> None:
        super().__init__(proto)
        self.ticks_done = 0
        self.end_reason = None
        self.published_at: list[float] = []

    def publish(self, k: int, realtime: bool = False) -> list:
        self.published_at.append(time.perf_counter())
        if k == STALL_TICK:
            time.sleep(STALL_S)
        return []

    def step(self, k: int, realtime: bool = False) -> list:  # the plant is stepped by publish/advance
        return []

    def advance(self, k: int) -> None:
        self.ticks_done = k + 1

    def heartbeat(self, k: int, name: str | None = None) -> list:
        return []


def _run(slip_after_s: float | None, channel: str) -> tuple[PlantHost, _StallingPlant]:
    proto = Protocol.load()
    logic = _StallingPlant(proto)
    host = PlantHost(
        logic,
        can.Bus(interface="virtual", channel=channel),
        realtime=True,
        lockstep_timeout_s=1.0,
        n_ticks=N_TICKS,
        tick_s=TICK_S,
        expected_hellos=[],
        slip_after_s=slip_after_s,
    )
    try:
        host.run()
    finally:
        host.bus.shutdown()
    return host, logic


def _short_spacings(times: list[float]) -> int:
    """How many consecutive publishes of `times` came less than half a tick apart (a catch-up burst)."""
    return sum(1 for a, b in zip(times, times[1:]) if b - a < 0.5 * TICK_S)


def test_a_stalled_plant_slips_its_clock_once_and_counts_it():
    host, logic = _run(2 * TICK_S, "clock-slip")
    stats = host.stats
    # the stall's slip is there (a busy machine may add others: a tick 2 ms late anywhere also slips)
    assert STALL_TICK + 1 in stats.slip_ticks, stats.slip_ticks
    assert stats.slip_s[stats.slip_ticks.index(STALL_TICK + 1)] >= STALL_S - TICK_S
    assert stats.deadline_misses < 15, stats.deadline_misses  # a catch-up is about 30
    slips = stats.as_dict()["clock_slips"]
    assert slips["count"] == len(stats.slip_ticks) and slips["total_ms"] >= 1e3 * (STALL_S - TICK_S)
    # after the slip the ticks keep the tick period: no burst of back-to-back ticks (a catch-up: 20 of 20)
    assert _short_spacings(logic.published_at[STALL_TICK + 1 : STALL_TICK + 22]) <= 3


def test_without_slipping_the_plant_catches_up_and_every_missed_tick_is_a_miss():
    host, logic = _run(None, "clock-catch-up")
    stats = host.stats
    assert stats.slip_ticks == [] and stats.as_dict()["clock_slips"]["count"] == 0
    assert stats.deadline_misses >= 20, stats.deadline_misses
    assert _short_spacings(logic.published_at[STALL_TICK + 1 : STALL_TICK + 22]) >= 15


def test_slip_after_must_be_positive():
    proto = Protocol.load()
    with pytest.raises(ValueError, match="slip_after_s"):
        PlantHost(
            _StallingPlant(proto),
            None,
            realtime=True,
            lockstep_timeout_s=1.0,
            n_ticks=1,
            tick_s=TICK_S,
            expected_hellos=[],
            slip_after_s=0.0,
        )


def test_the_scenario_key_sets_the_slip_threshold_and_zero_turns_slipping_off():
    from emulator.errors import UsageError
    from emulator.scenario import load as load_scenario
    from tests.cli import REPO

    demo = REPO / "scenarios" / "demo.toml"
    assert load_scenario(demo).realtime_slip_after_s == pytest.approx(2e-3)  # default: 2 ticks of 1 ms
    assert load_scenario(demo, overrides=["bench.realtime_slip_after_ticks=5"]).realtime_slip_after_s == (
        pytest.approx(5e-3)
    )
    assert load_scenario(demo, overrides=["bench.realtime_slip_after_ticks=0"]).realtime_slip_after_s is None
    with pytest.raises(UsageError, match="realtime_slip_after_ticks must be >= 0"):
        load_scenario(demo, overrides=["bench.realtime_slip_after_ticks=-1"])
