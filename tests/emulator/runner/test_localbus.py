"""The `local` bus: delivery and order, receive filters, and when a receiver is woken (defer_wake, poll_s)."""

import inspect
import os
import threading
import time

import can
import pytest

from emulator.runner.localbus import LocalBus
from emulator.runner.onecpu import OneCpu


def _msg(frame_id: int, payload: int = 0, extended: bool = False) -> can.Message:
    return can.Message(arbitration_id=frame_id, data=bytes([payload]), is_extended_id=extended)


@pytest.fixture
def buses():
    opened = []

    def make(channel, **kwargs):
        bus = LocalBus(channel, **kwargs)
        opened.append(bus)
        return bus

    yield make
    for bus in opened:
        bus.shutdown()


def test_frames_reach_every_other_bus_in_order_and_filters_apply_before_the_queue(buses):
    sender = buses("order")
    everything = buses("order")
    only_1 = buses("order", receive_ids=[1])
    for i in range(5):
        sender.send(_msg(1, i))
        sender.send(_msg(2, i))
    sender.send(_msg(1, 9, extended=True))  # an extended ID never passes a filter
    got = [(m.arbitration_id, m.data[0]) for m in iter(lambda: everything.recv(0), None)]
    assert got == [(i, p) for p in range(5) for i in (1, 2)] + [(1, 9)]
    assert [m.data[0] for m in iter(lambda: only_1.recv(0), None)] == list(range(5))
    assert sender.recv(0) is None  # not its own frames (receive_own_messages is off)
    assert buses("order-2").recv(0) is None  # another channel is another bus


def test_a_can_filter_set_by_the_user_still_applies(buses):
    sender, receiver = buses("filters"), buses("filters")
    receiver.set_filters([{"can_id": 2, "can_mask": 0x7FF, "extended": False}])
    sender.send(_msg(1))
    sender.send(_msg(2))
    assert receiver.recv(0.1).arbitration_id == 2  # python-can's recv: the filtered-out frame is skipped
    assert receiver.recv(0) is None


def test_a_blocked_receiver_is_woken_by_a_frame_and_times_out_without_one(buses):
    sender, receiver = buses("wake"), buses("wake")
    t0 = time.monotonic()
    assert receiver.recv(timeout=0.05) is None
    assert time.monotonic() - t0 >= 0.045
    got = []
    th = threading.Thread(target=lambda: got.append(receiver.recv(timeout=5)))
    th.start()
    time.sleep(0.05)  # the receiver is blocked now
    t0 = time.monotonic()
    sender.send(_msg(7))
    th.join(timeout=5)
    assert got and got[0].arbitration_id == 7
    assert time.monotonic() - t0 < 1.0  # woken by the frame, not by its 5 s timeout


def test_defer_wake_wakes_a_receiver_when_the_sender_blocks_and_each_block_wakes_one(buses):
    """The baton: a frame from a defer_wake bus wakes its blocked receiver only when the sender blocks in
    recv; receivers queued by several frames wake one per block, in the order they were queued."""
    sender = buses("baton", defer_wake=True)
    first, second = buses("baton", receive_ids=[1]), buses("baton", receive_ids=[2])
    order: list[str] = []

    def wait(name, bus):
        if bus.recv(timeout=10) is not None:
            order.append(name)
            time.sleep(0.05)  # still busy when the next one could wake: it must wait for this block
            bus.recv(timeout=0.2)  # blocks: passes the baton on

    threads = [threading.Thread(target=wait, args=a) for a in (("first", first), ("second", second))]
    for th in threads:
        th.start()
    deadline = time.monotonic() + 30
    while not (first._waiting and second._waiting) and time.monotonic() < deadline:
        time.sleep(0.01)  # until both are blocked in recv (a loaded machine may start threads late)
    assert first._waiting and second._waiting
    sender.send(_msg(1))
    sender.send(_msg(2))
    time.sleep(0.2)
    assert order == []  # the sender has not blocked: nobody woke (their timeout is 10 s)
    t0 = time.monotonic()
    assert sender.recv(timeout=1.0) is None  # the sender blocks: the first queued receiver wakes
    for th in threads:
        th.join(timeout=5)
    assert order == ["first", "second"]
    assert time.monotonic() - t0 < 5.0


def test_a_deferred_wake_is_given_when_its_sender_shuts_down(buses):
    sender, receiver = buses("baton-end", defer_wake=True), buses("baton-end")
    got = []
    th = threading.Thread(target=lambda: got.append(receiver.recv(timeout=10)))
    th.start()
    time.sleep(0.05)
    sender.send(_msg(3))
    t0 = time.monotonic()
    sender.shutdown()
    th.join(timeout=10)
    assert got and got[0].arbitration_id == 3
    assert time.monotonic() - t0 < 5.0


def test_a_polling_receiver_is_never_woken_by_frames_but_gets_every_one_in_order(buses):
    sender, recorder = buses("poll"), buses("poll", poll_s=0.02)
    got = []

    def record():
        while len(got) < 100:
            msg = recorder.recv(timeout=1.0)
            if msg is not None:
                got.append(msg.data[0])

    th = threading.Thread(target=record)
    th.start()
    for i in range(100):
        sender.send(_msg(1, i))
        if i % 10 == 0:
            time.sleep(0.005)
    th.join(timeout=10)
    assert got == list(range(100))
    assert not recorder._waiting  # it sleeps, it never waits to be woken


def test_one_cpu_pins_the_threads_that_ask_to_one_allowed_cpu_or_says_why_not():
    pin = OneCpu(enabled=True)
    seen = []

    def body():
        pin.place_current_thread()
        seen.append((os.sched_getaffinity(0), os.sched_getscheduler(0)))

    if not pin.enabled:
        assert pin.report() == {"pinned": False, "reason": pin.reason, "policy": pin.policy}
        return

    th = threading.Thread(target=body)
    th.start()
    th.join()
    assert seen == [({pin.cpu}, os.SCHED_BATCH if pin.batch else os.SCHED_OTHER)]
    assert pin.cpu in pin.allowed
    pin._next_look = 0.0  # look now
    pin.rebalance()
    report = pin.report()
    assert report["pinned"] and report["cpus"][-1] == pin.cpu and report["moves"] == len(report["cpus"]) - 1
    assert OneCpu(enabled=False, batch=False).report() == {
        "pinned": False,
        "reason": "not asked for",
        "policy": "SCHED_OTHER",
    }


def test_python_can_message_takes_the_positional_order_the_hosts_send_with():
    """`NodeHost.send` and the udp_multicast receive (`LayoutUdpMulticastBus._recv_internal`) build their
    frames with positional arguments (faster than keywords): python-can's Message must keep that order."""
    assert tuple(inspect.signature(can.Message).parameters)[:13] == (
        "timestamp",
        "arbitration_id",
        "is_extended_id",
        "is_remote_frame",
        "is_error_frame",
        "channel",
        "dlc",
        "data",
        "is_fd",
        "is_rx",
        "bitrate_switch",
        "error_state_indicator",
        "check",
    )
