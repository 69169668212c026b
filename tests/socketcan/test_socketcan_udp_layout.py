"""udp_multicast's transport layout (one group per message): the kernel delivers to a node only what it joined.

Runs inside scripts/netns-run (multicast never leaves the machine); marked vm_host: no vcan needed, on the
host as root (skipped otherwise, with the reason).
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
NETNS_RUN = REPO / "scripts" / "netns-run"

pytestmark = pytest.mark.vm_host

LAYOUT_CHECK = """
import json, time, can
from can.interfaces.udp_multicast import UdpMulticastBus
from emulator.protocol import Protocol
from emulator.runner.busspec import BusSpec

proto = Protocol.load()
ids = [m.frame_id for m in proto.specs()]
spec = BusSpec("udp_multicast", "239.74.163.2")
sender = spec.open(receive_ids=(), bench_ids=ids)
ecu = spec.open(receive_ids=[proto.frame_id("SUP_MotorCmd"), proto.frame_id("PLANT_Tick")], bench_ids=ids)
recorder = spec.open(bench_ids=ids)
plain = UdpMulticastBus("239.74.163.2")  # a plain python-can tool on the bench group
for frame_id in ids:
    sender.send(can.Message(arbitration_id=frame_id, data=b"\\x01\\x02", is_extended_id=False))
sender.send(can.Message(arbitration_id=0x12345, data=b"\\x03", is_extended_id=True))
plain.send(can.Message(arbitration_id=0x123, data=b"\\x04", is_extended_id=False))  # foreign
time.sleep(0.3)

def drain(bus):
    out = []
    while (msg := bus.recv(0.05)) is not None:
        out.append([msg.arbitration_id, msg.is_extended_id])
    return out

print(json.dumps({"ecu": drain(ecu), "recorder": drain(recorder), "plain": drain(plain),
                  "sender": drain(sender), "ids": ids}))
for bus in (sender, ecu, recorder, plain):
    bus.shutdown()
"""


def _in_netns(script: str) -> dict:
    """Runs `script` in a private network namespace; the JSON of its last output line."""
    done = subprocess.run(
        [str(NETNS_RUN), "--", sys.executable, "-c", script],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=REPO,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.fixture(autouse=True)
def _root_only():
    if os.geteuid() != 0:
        pytest.skip("netns-run needs root (unshare --net)")


def test_each_bus_gets_only_the_groups_it_joined_and_the_recorder_everything():
    seen = _in_netns(LAYOUT_CHECK)
    ids = seen["ids"]
    sup_cmd, tick = 0x50, 0xA0
    assert sorted(f for f, _ in seen["ecu"]) == [sup_cmd, tick]  # nothing else reached the filtered bus
    recorded = sorted((f, ext) for f, ext in seen["recorder"])
    assert recorded == sorted([(f, False) for f in ids] + [(0x12345, True), (0x123, False)])
    # a plain python-can bus keeps Linux's IP_MULTICAST_ALL: it gets every group joined on the host, so
    # python-can's own tools still see the whole bench (and its own frame, udp loops it back)
    assert sorted(tuple(frame) for frame in seen["plain"]) == recorded
    assert seen["sender"] == []  # a bus that joined nothing hears nothing, not even its own frames


RECEIVE_CHECK = """
import json, socket, time, can, msgpack
from can.interfaces.udp_multicast import UdpMulticastBus
from emulator.protocol import Protocol
from emulator.runner.udpbus import LayoutUdpMulticastBus

ids = [m.frame_id for m in Protocol.load().specs()]
group, port = "239.74.163.9", 43121
sender = LayoutUdpMulticastBus(group, port=port, bench_ids=ids, fd=True)
lean = LayoutUdpMulticastBus(group, port=port, bench_ids=ids, fd=True)
plain = UdpMulticastBus(group, port=port, fd=True)
classic = LayoutUdpMulticastBus(group, port=port, bench_ids=ids, fd=False)  # opened without FD
sent = [
    can.Message(arbitration_id=ids[0], data=b"\\x01\\x02", is_extended_id=False),
    can.Message(arbitration_id=ids[1], data=bytes(range(12)), is_extended_id=False, is_fd=True,
                bitrate_switch=True),
    can.Message(arbitration_id=0x1ABCDEF, data=b"", is_extended_id=True),
]
for msg in sent:
    sender.send(msg)
raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
raw.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
raw.sendto(b"\\xc1 not msgpack", (group, port))  # a datagram that is no packed message
# a packed message with only some of python-can 4's fields (another sender's): python-can's keyword path
raw.sendto(msgpack.packb({"arbitration_id": 0x123, "data": b"\\x05", "is_extended_id": False},
                         use_bin_type=True), (group, port))
time.sleep(0.3)

def drain(bus):
    out, errors = [], 0
    while True:
        try:
            msg = bus.recv(0.05)
        except can.CanOperationError:
            errors += 1
            continue
        if msg is None:
            return out, errors
        out.append([msg.arbitration_id, msg.is_extended_id, msg.is_fd, msg.bitrate_switch, msg.dlc,
                    msg.data.hex(), msg.is_rx, msg.timestamp > 1e9])

print(json.dumps({"lean": drain(lean), "plain": drain(plain), "classic": drain(classic)}))
"""


def test_the_bench_receive_path_gives_python_cans_messages_and_errors():
    """LayoutUdpMulticastBus._recv_internal (python-can's path folded into one function) against python-can's
    own bus on the same datagrams: the same messages (one packed with only some fields), one
    CanOperationError for a datagram that is no packed message (a node's host counts it and goes on), and
    the FD frame dropped by a bus opened without FD."""
    seen = _in_netns(RECEIVE_CHECK)
    lean, lean_errors = seen["lean"]
    plain, plain_errors = seen["plain"]
    assert len(lean) == 4 and lean == plain
    assert lean[3][0] == 0x123 and lean[3][5] == "05"  # the partial one, through the keyword path
    assert lean_errors == plain_errors == 1
    classic, classic_errors = seen["classic"]
    assert [m[0] for m in classic] == [m[0] for m in lean if not m[2]] and classic_errors == 1


DROPS_CHECK = """
import json, socket, time, can
from emulator.protocol import Protocol
from emulator.runner.busspec import BusSpec

proto = Protocol.load()
ids = [m.frame_id for m in proto.specs()]
spec = BusSpec("udp_multicast", "239.74.163.2")
sender = spec.open(receive_ids=(), bench_ids=ids)
recorder = spec.open(bench_ids=ids)  # every frame: the bench gives it a wide buffer
granted = recorder._multicast._socket.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
narrow = spec.open(bench_ids=ids)
narrow._multicast._socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # about two datagrams
sent = 2000
for i in range(sent):
    sender.send(can.Message(arbitration_id=ids[i % len(ids)], data=bytes(8), is_extended_id=False))
time.sleep(0.3)

def count(bus):
    n = 0
    while bus.recv(0.05) is not None:
        n += 1
    return n

out = {"sent": sent, "granted": granted}
for name, bus in (("recorder", recorder), ("narrow", narrow)):
    out[name] = {"received": count(bus), "drops": bus.dropped_datagrams()}
print(json.dumps(out))
for bus in (sender, recorder, narrow):
    bus.shutdown()
"""


def test_the_recorders_socket_holds_a_backlog_and_the_kernels_drops_are_counted():
    """The whole-bench bus (the recorder's) gets a wide receive buffer, so a backlog of 2000 frames is
    kept whole; a socket with a narrow one loses most of them, and `dropped_datagrams` (the kernel's own
    count, /proc/net/udp) says exactly how many: received + dropped = sent."""
    seen = _in_netns(DROPS_CHECK)
    assert seen["granted"] >= 8 << 20
    assert seen["recorder"] == {"received": seen["sent"], "drops": 0}
    narrow = seen["narrow"]
    assert narrow["received"] < seen["sent"] // 10
    assert narrow["received"] + narrow["drops"] == seen["sent"]
