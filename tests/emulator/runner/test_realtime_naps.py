"""Realtime naps of the nodes that compute nothing per tick: the injector sleeps between its due ticks (a
heartbeat every 100 ms, a node fault) and the recorder between drains, so that PLANT_Tick and the other
frames wait in their sockets together instead of waking them (and costing the sender the wake-up) frame by
frame. Nothing is skipped: every queued frame is still taken, in order, and the heartbeats go out on their
ticks. Lockstep never naps."""

from __future__ import annotations

import threading
import time

import can

from emulator import scenario as scenario_mod
from emulator.nodes.factory import build_logic
from emulator.nodes.injector import MAX_NAP_S, NAP_LEAD_TICKS
from emulator.nodes.recorder import NAP_MAX_FRAMES, Recorder, bench_end_detector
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


def _run_recorder(tmp_path, nap_s: float, frames_per_burst: int, bursts: int):
    proto = Protocol.load()
    channel = f"naps-recorder-{nap_s}-{frames_per_burst}"
    recorder = Recorder(
        can.Bus(interface="virtual", channel=channel),
        tmp_path / "can.log",
        "vcan0",
        end_of_run=bench_end_detector(proto),
        drain_quiet_s=0.05,
        nap_s=nap_s,
    )
    thread = threading.Thread(target=recorder.run, daemon=True)
    thread.start()
    sender = can.Bus(interface="virtual", channel=channel)
    sent = 0
    for burst in range(bursts):
        for i in range(frames_per_burst):
            sender.send(
                can.Message(arbitration_id=0x60, data=bytes([burst % 256, i % 256]), is_extended_id=False)
            )
            sent += 1
        time.sleep(0.002)
    sender.send(_tick(proto, bursts, BENCH_STOPPING))
    thread.join(timeout=10)
    sender.shutdown()
    recorder.bus.shutdown()
    lines = (tmp_path / "can.log").read_text().splitlines()
    return recorder, sent + 1, lines


def test_a_napping_recorder_logs_every_frame_in_order(tmp_path):
    recorder, sent, lines = _run_recorder(tmp_path, 0.005, 10, 60)
    assert recorder.naps >= 10 and recorder.stats()["naps"] == recorder.naps
    assert len(lines) == sent == recorder.frames
    data = [line.split("#")[1] for line in lines[:-1]]
    assert data == [f"{b % 256:02X}{i:02X}" for b in range(60) for i in range(10)]


class _ScriptedBus:
    """Plays a receive script to the recorder (a frame, or None: nothing queued) and notes each receive's
    timeout with the recorder's nap count at that moment; after the script, the bench's stopping tick,
    then nothing."""

    def __init__(self, script: list, stop_frame: can.Message) -> None:
        self.script = [*script, stop_frame]
        self.calls: list[tuple[float | None, int]] = []
        self.recorder: Recorder | None = None

    def recv(self, timeout: float | None = None):
        self.calls.append((timeout, self.recorder.naps if self.recorder else -1))
        return self.script.pop(0) if self.script else None


def test_after_a_drain_of_many_frames_the_recorder_waits_for_the_next_frame_instead_of_napping(tmp_path):
    """A backlog of NAP_MAX_FRAMES or more (a 20 kHz io link, a flood) could overrun the socket during a
    nap: after such a drain the recorder blocks for the next frame; after a short drain it naps."""
    proto = Protocol.load()
    frame = can.Message(arbitration_id=0x60, data=b"\x01", is_extended_id=False)
    backlog = NAP_MAX_FRAMES + 50
    script = [frame] * backlog + [None, frame, None, None]
    bus = _ScriptedBus(script, _tick(proto, 1, BENCH_STOPPING))
    recorder = Recorder(bus, tmp_path / "can.log", "vcan0", end_of_run=bench_end_detector(proto), nap_s=0.001)
    bus.recorder = recorder
    recorder.run()
    timeouts = [t for t, _ in bus.calls]
    assert timeouts[: backlog + 1] == [0.0] * (backlog + 1)  # draining, until the queue is empty
    assert timeouts[backlog + 1] == recorder.poll_s  # then one blocking receive: no nap after the backlog
    assert bus.calls[backlog + 1][1] == 0
    assert timeouts[backlog + 2 : backlog + 5] == [0.0, 0.0, 0.0]  # a short drain (one frame), then naps
    assert recorder.naps == 2 and bus.calls[backlog + 3][1] == 1
    assert recorder.frames == backlog + 2


def test_a_lockstep_recorder_never_naps(tmp_path):
    recorder, sent, lines = _run_recorder(tmp_path, 0.0, 10, 20)
    assert len(lines) == sent and recorder.naps == 0 and recorder.stats()["naps"] is None
