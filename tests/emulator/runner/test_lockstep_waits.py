"""A lockstep NodeHost on a python-can virtual bus: what it waits for, and what it counts when it gives up.

A minimal logic uses `PLANT_SteerReq` of tick k (its trigger) and `PLANT_Vehicle` of tick k-1; this test
plays the plant and never sends `PLANT_Vehicle(0)`. With no fault scheduled that is an unscheduled absence:
tick 1 waits the wall-clock timeout, then runs, counted in `lockstep_unscheduled_timeouts`. With a
frame_drop rule on that frame the schedule says it will not come: tick 1 runs at once, no timeout.
"""

from __future__ import annotations

import threading
import time

import can
import pytest

from emulator.nodes.base import NodeLogic
from emulator.protocol import Protocol
from emulator.protocol.bench import BENCH_RUNNING, BENCH_STOPPING, bench_tick_signals
from emulator.runner.fault_schedule import FaultSchedule
from emulator.runner.host import NodeHost
from emulator.scenario import load as load_scenario
from tests.cli import REPO

TIMEOUT_S = 1.0


class _Listener(NodeLogic):
    name = "supervisor"
    inputs = {"PLANT_SteerReq": 0, "PLANT_Vehicle": -1}
    trigger = "PLANT_SteerReq"

    def __init__(self, proto: Protocol) -> None:
        super().__init__(proto)
        self.stepped: list[tuple[int, float]] = []

    def step(self, k: int, realtime: bool = False) -> list:
        self.consume("PLANT_Vehicle", self.proto.receiver("PLANT_Vehicle", 0.01), k, realtime)
        self.stepped.append((k, time.monotonic()))
        return []


def _frame(proto: Protocol, name: str, k: int) -> can.Message:
    codec = proto.codec(name)
    signals = {s.name: 0 for s in codec.signals} | (
        bench_tick_signals(k, BENCH_RUNNING) if name == "PLANT_Tick" else {"Tick": k}
    )
    return can.Message(arbitration_id=proto.frame_id(name), data=codec.encode(signals), is_extended_id=False)


def _run_two_ticks(channel: str, faults: str) -> tuple[NodeHost, _Listener, float]:
    """Ticks 0 and 1 (PLANT_Vehicle(0), and so any later one that would say it was lost, never sent); the
    host's wall time from tick 0 to tick 1."""
    proto = Protocol.load()
    scenario = load_scenario(REPO / "scenarios" / "demo.toml", overrides=[f"faults=[{faults}]"])
    logic = _Listener(proto)
    plant = can.Bus(interface="virtual", channel=channel)
    host = NodeHost(
        logic,
        can.Bus(interface="virtual", channel=channel),
        realtime=False,
        lockstep_timeout_s=TIMEOUT_S,
        schedule=FaultSchedule.from_scenario(proto, scenario),
    )
    thread = threading.Thread(target=host.run, daemon=True)
    thread.start()
    try:
        for k in (0, 1):
            plant.send(_frame(proto, "PLANT_Tick", k))
            plant.send(_frame(proto, "PLANT_SteerReq", k))
        deadline = time.monotonic() + 10 * TIMEOUT_S
        while len(logic.stepped) < 2 and time.monotonic() < deadline:
            time.sleep(0.01)
        stop = _frame(proto, "PLANT_Tick", 2)
        stop.data = bytearray(proto.codec("PLANT_Tick").encode(bench_tick_signals(2, BENCH_STOPPING)))
        plant.send(stop)
        thread.join(timeout=5)
    finally:
        plant.shutdown()
        host.bus.shutdown()
    assert [k for k, _ in logic.stepped] == [0, 1]
    return host, logic, logic.stepped[1][1] - logic.stepped[0][1]


@pytest.mark.slow
def test_an_absence_no_fault_scheduled_waits_the_timeout_and_is_counted():
    host, logic, waited_s = _run_two_ticks("lockstep-waits-unscheduled", "")
    assert waited_s >= TIMEOUT_S
    assert host.stats.as_dict()["lockstep_unscheduled_timeouts"] == 1
    assert logic.rx.late_or_missing == {"PLANT_Vehicle": 1}


def test_a_frame_the_schedule_drops_is_noted_at_once_and_not_waited_for():
    drop = '{t = 0.0, kind = "frame_drop", message = "PLANT_Vehicle", duration_s = 0.0}'
    host, logic, waited_s = _run_two_ticks("lockstep-waits-scheduled", drop)
    assert waited_s < TIMEOUT_S / 2
    assert host.stats.as_dict()["lockstep_unscheduled_timeouts"] == 0
    assert logic.rx.late_or_missing == {"PLANT_Vehicle": 1}  # counted as offline counts it
