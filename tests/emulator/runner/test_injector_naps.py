"""Realtime naps of the injector, the node that computes nothing per tick: it sleeps between its due ticks
(a heartbeat every 100 ms, a node fault), so that the PLANT_Tick frames wait in its socket together instead
of waking it one by one. Nothing is skipped: every queued frame is still taken, in order, and the heartbeats
go out on their ticks. Lockstep never naps."""

from __future__ import annotations

import threading
import time

import can

from emulator import scenario as scenario_mod
from emulator.nodes.factory import build_logic
from emulator.nodes.injector import MAX_NAP_S, NAP_LEAD_TICKS
from emulator.protocol import Protocol
from emulator.protocol.bench import BENCH_RUNNING, BENCH_STOPPING, bench_tick_signals
from emulator.runner.host import NodeHost

TICK_S = 0.001


def _scenario(faults: list[dict] | None = None):
    return scenario_mod.validate({"name": "t", "duration_s": 1.0, "tick_s": TICK_S, "faults": faults or []})


def _tick(proto: Protocol, k: int, state: int = BENCH_RUNNING) -> can.Message:
    return can.Message(
        arbitration_id=proto.frame_id("PLANT_Tick"),
        data=proto.codec("PLANT_Tick").encode(bench_tick_signals(k, state)),
        is_extended_id=False,
    )


def test_the_injector_may_sleep_until_shortly_before_its_next_heartbeat_or_node_fault():
    proto = Protocol.load()
    logic = build_logic("injector", _scenario(), proto)
    assert logic.realtime_nap_s(0) == MAX_NAP_S  # 98 ticks to the heartbeat of tick 100: the cap
    assert logic.realtime_nap_s(95) == (100 - 95 - NAP_LEAD_TICKS) * TICK_S
    assert logic.realtime_nap_s(100 - NAP_LEAD_TICKS) == 0.0
    assert logic.realtime_nap_s(99) == 0.0
    freeze = {"t": 0.05, "kind": "node_freeze", "node": "ecu1", "duration_s": 0.01}
    logic = build_logic("injector", _scenario([freeze]), proto)
    assert logic.realtime_nap_s(40) == (50 - 40 - NAP_LEAD_TICKS) * TICK_S
    assert logic.realtime_nap_s(49) == 0.0


def _injector_host(proto: Protocol, channel: str, realtime: bool):
    logic = build_logic("injector", _scenario(), proto)
    host = NodeHost(
        logic,
        can.Bus(interface="virtual", channel=channel),
        realtime=realtime,
        lockstep_timeout_s=1.0,
        hello_name="FI_Hello",
    )
    return host, threading.Thread(target=host.run, daemon=True)


def _play_ticks(proto: Protocol, channel: str, realtime: bool, n: int) -> tuple[NodeHost, list[int]]:
    """Plays the plant's clock to an injector host at 1 kHz; returns the host and the ticks after which
    its heartbeats (FI_Hello) came."""
    host, thread = _injector_host(proto, channel, realtime)
    plant = can.Bus(interface="virtual", channel=channel)
    thread.start()
    heartbeats: list[int] = []
    try:
        start = time.perf_counter()
        for k in range(n):
            time.sleep(max(0.0, start + k * TICK_S - time.perf_counter()))
            plant.send(_tick(proto, k))
            while (msg := plant.recv(0)) is not None:
                if msg.arbitration_id == proto.frame_id("FI_Hello"):
                    heartbeats.append(k)
        time.sleep(0.05)
        while (msg := plant.recv(0)) is not None:
            if msg.arbitration_id == proto.frame_id("FI_Hello"):
                heartbeats.append(n)
    finally:
        plant.send(_tick(proto, n, BENCH_STOPPING))
        thread.join(timeout=5)
        plant.shutdown()
        host.bus.shutdown()
    return host, heartbeats


def test_a_realtime_injector_naps_yet_sends_every_heartbeat_within_a_few_ticks_of_its_tick():
    proto = Protocol.load()
    host, heartbeats = _play_ticks(proto, "naps-realtime", True, 350)
    assert host.stats.extra["realtime_naps"] >= 10  # about 5 per 100 ticks
    assert len(heartbeats) == 3  # ticks 100, 200, 300: none lost, none doubled
    for due, seen in zip((100, 200, 300), heartbeats):
        # sent when its tick's frame is taken: on an idle machine within a tick or two, so half a period
        # is room for a loaded one (a nap that slept through the tick would miss it by up to MAX_NAP_S)
        assert due <= seen < due + 50, heartbeats


def test_a_lockstep_injector_never_naps():
    proto = Protocol.load()
    host, heartbeats = _play_ticks(proto, "naps-lockstep", False, 120)
    assert "realtime_naps" not in host.stats.extra
    assert len(heartbeats) == 1
