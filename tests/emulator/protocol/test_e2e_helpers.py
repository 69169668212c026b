"""E2E helpers for stand-in nodes: python-can's send_periodic modifier and the protecting bus wrapper."""

import time

import can
import e2e.p01
import pytest

from emulator.protocol import E2EBus, e2e_modifier


def _payload(proto, name: str) -> bytes:
    message = proto.message(name)
    return message.encode({s.name: 0 for s in message.signals})


def test_the_modifier_writes_counter_and_crc_that_the_bench_receiver_accepts(proto):
    receiver = proto.receiver("SUP_MotorCmd")
    modify = e2e_modifier("SUP_MotorCmd", proto=proto)
    msg = can.Message(arbitration_id=proto.frame_id("SUP_MotorCmd"), data=_payload(proto, "SUP_MotorCmd"))
    statuses = []
    for k in range(20):
        modify(msg)
        assert msg.data[1] & 0x0F == k % 15
        assert e2e.p01.e2e_p01_check(
            bytearray(msg.data), proto.data_id("SUP_MotorCmd"), data_id_mode=e2e.p01.E2E_P01_DATAID_BOTH
        )
        statuses.append(receiver.receive(bytes(msg.data), k * 1e-3).status.name)
    assert statuses[0] == "INITIAL" and set(statuses[1:]) == {"OK"}


def test_the_modifier_takes_a_frame_id_or_a_cantools_message_and_refuses_an_unprotected_one(proto):
    by_id = e2e_modifier(proto.frame_id("ECU1_Status"), proto=proto)
    by_message = e2e_modifier(proto.message("ECU1_Status"), proto=proto)
    a = can.Message(data=_payload(proto, "ECU1_Status"))
    b = can.Message(data=_payload(proto, "ECU1_Status"))
    by_id(a)
    by_message(b)
    assert a.data == b.data
    with pytest.raises(ValueError, match="no E2E"):
        e2e_modifier("PLANT_Tick", proto=proto)


def test_send_periodic_through_the_e2e_bus_protects_every_frame(proto):
    sender = E2EBus(can.Bus(interface="virtual", channel="e2e-helper-test"), proto)
    listener = can.Bus(interface="virtual", channel="e2e-helper-test")
    try:
        cmd = can.Message(
            arbitration_id=proto.frame_id("SUP_MotorCmd"),
            data=_payload(proto, "SUP_MotorCmd"),
            is_fd=True,
            is_extended_id=False,
        )
        tick = can.Message(arbitration_id=proto.frame_id("PLANT_Tick"), data=bytes(5), is_extended_id=False)
        task = sender.send_periodic(cmd, 0.002)
        sender.send(tick)
        got = []
        deadline = time.monotonic() + 5.0
        while len(got) < 10 and time.monotonic() < deadline:
            msg = listener.recv(0.1)
            if msg is not None and msg.arbitration_id == cmd.arbitration_id:
                got.append(msg)
            elif msg is not None:
                assert bytes(msg.data) == bytes(5)  # an unprotected frame passes unchanged
        task.stop()
    finally:
        sender.shutdown()
        listener.shutdown()
    assert [m.data[1] & 0x0F for m in got] == list(range(10))
    data_id = proto.data_id("SUP_MotorCmd")
    assert all(
        e2e.p01.e2e_p01_check(bytearray(m.data), data_id, data_id_mode=e2e.p01.E2E_P01_DATAID_BOTH)
        for m in got
    )
