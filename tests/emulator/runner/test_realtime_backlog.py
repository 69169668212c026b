"""A realtime NodeHost that was stalled runs its newest tick, not the backlog queued meanwhile.

A minimal logic (trigger `PLANT_SteerReq`, as in test_lockstep_waits) on a python-can virtual bus: this test
plays the plant and queues the frames of BACKLOG ticks before the host starts, so they wait in its queue as
they would in a stalled process's socket. The host must run one tick, the newest, with the newest value of
the input, and count the ticks it passed over. Frames that arrive on time are each run, none skipped.
"""

from __future__ import annotations

import threading
import time

import can

from emulator.nodes.base import NodeLogic
from emulator.protocol import Protocol
from emulator.protocol.bench import BENCH_RUNNING, BENCH_STOPPING, bench_tick_signals
from emulator.runner.host import STALE_FRAME_S, NodeHost

BACKLOG = 30


class _Listener(NodeLogic):
    name = "supervisor"
    inputs = {"PLANT_SteerReq": 0}
    trigger = "PLANT_SteerReq"

    def __init__(self, proto: Protocol) -> None:
        super().__init__(proto)
        self.steer_rx = proto.receiver("PLANT_SteerReq", 0.01)
        self.stepped: list[tuple[int, int]] = []  # (tick, the Tick of the request used)

    def step(self, k: int, realtime: bool = False) -> list:
        request = self.consume("PLANT_SteerReq", self.steer_rx, k, realtime)
        self.stepped.append((k, int(request["Tick"]) if request is not None else -1))
        return []


def _frame(proto: Protocol, name: str, k: int, state: int = BENCH_RUNNING) -> can.Message:
    codec = proto.codec(name)
    signals = {s.name: 0 for s in codec.signals} | (
        bench_tick_signals(k, state) if name == "PLANT_Tick" else {"Tick": k}
    )
    return can.Message(arbitration_id=proto.frame_id(name), data=codec.encode(signals), is_extended_id=False)


def _host(proto: Protocol, channel: str) -> tuple[NodeHost, _Listener, threading.Thread]:
    logic = _Listener(proto)
    host = NodeHost(
        logic, can.Bus(interface="virtual", channel=channel), realtime=True, lockstep_timeout_s=1.0
    )
    return host, logic, threading.Thread(target=host.run, daemon=True)


def _stop(proto: Protocol, plant: can.BusABC, host: NodeHost, thread: threading.Thread, k: int) -> None:
    plant.send(_frame(proto, "PLANT_Tick", k, BENCH_STOPPING))
    thread.join(timeout=5)
    plant.shutdown()
    host.bus.shutdown()


def _wait_for(logic: _Listener, n: int) -> None:
    deadline = time.monotonic() + 5.0
    while len(logic.stepped) < n and time.monotonic() < deadline:
        time.sleep(0.001)


def test_a_stalled_node_runs_the_newest_tick_and_counts_the_backlog_it_passed_over():
    proto = Protocol.load()
    host, logic, thread = _host(proto, "realtime-backlog")
    plant = can.Bus(interface="virtual", channel="realtime-backlog")
    for k in range(BACKLOG):
        plant.send(_frame(proto, "PLANT_Tick", k))
        plant.send(_frame(proto, "PLANT_SteerReq", k))
    time.sleep(10 * STALE_FRAME_S)  # the frames wait, as in a stalled process's socket
    thread.start()
    try:
        _wait_for(logic, 1)
        time.sleep(0.05)  # a host that stepped through the backlog would have done so by now
    finally:
        _stop(proto, plant, host, thread, BACKLOG)
    assert logic.stepped == [(BACKLOG - 1, BACKLOG - 1)]
    assert host.stats.extra["realtime_ticks_skipped"] == BACKLOG - 1


def test_frames_that_come_on_time_are_each_run():
    proto = Protocol.load()
    host, logic, thread = _host(proto, "realtime-on-time")
    plant = can.Bus(interface="virtual", channel="realtime-on-time")
    thread.start()
    try:
        for k in range(5):
            plant.send(_frame(proto, "PLANT_Tick", k))
            plant.send(_frame(proto, "PLANT_SteerReq", k))
            _wait_for(logic, k + 1)
    finally:
        _stop(proto, plant, host, thread, 5)
    assert logic.stepped == [(k, k) for k in range(5)]
    assert host.stats.extra["realtime_ticks_skipped"] == 0
