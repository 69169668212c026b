"""The injector's gateway forwards what a segment had queued when the run stopped."""

from __future__ import annotations

import threading
import uuid
from pathlib import Path

import can

from emulator.nodes.gateway import Gateway
from emulator.protocol import Protocol
from emulator.scenario import load

DEMO = Path(__file__).resolve().parents[3] / "scenarios" / "demo.toml"


def _virtual(channel: str) -> can.BusABC:
    return can.Bus(interface="virtual", channel=channel, receive_own_messages=False)


def test_frames_queued_before_the_stop_are_forwarded() -> None:
    proto = Protocol.load()
    scenario = load(DEMO)
    main_channel, segment_channel = (f"gw-{uuid.uuid4().hex}-{side}" for side in ("main", "seg"))
    main_side, main_gw = _virtual(main_channel), _virtual(main_channel)
    seg_side, seg_gw = _virtual(segment_channel), _virtual(segment_channel)
    stop = threading.Event()
    gateway = Gateway(proto, scenario, main_gw, {"ecu1": seg_gw}, poll_s=0.01, stop_event=stop)
    try:
        # queued on the segment before the gateway looks at it, as a loaded machine leaves the last io period
        for counter in range(50):
            seg_side.send(can.Message(arbitration_id=0x60, data=bytes([counter] * 8), is_extended_id=False))
        stop.set()
        runner = threading.Thread(target=gateway.run)
        runner.start()
        runner.join(timeout=10)
        assert not runner.is_alive()
        received = []
        while (msg := main_side.recv(timeout=0)) is not None:
            received.append(msg.data[0])
        assert received == list(range(50))
    finally:
        for bus in (main_side, main_gw, seg_side, seg_gw):
            bus.shutdown()
