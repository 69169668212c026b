"""python-can's socketcan bus between two OS processes on vcan0 (classical and CAN FD frames)."""

import os
import subprocess
import sys
from pathlib import Path

import can

PEER = Path(__file__).with_name("socketcan_echo_peer.py")


def test_two_processes_exchange_classical_and_fd_frames(vcan_channel, candump_capture):
    count = 40
    capture = candump_capture(vcan_channel)
    peer = subprocess.Popen(
        [sys.executable, str(PEER), vcan_channel, str(count)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        ready = peer.stdout.readline().split()
        assert ready[:1] == ["READY"], peer.stderr.read()
        peer_pid = int(ready[1])
        assert peer_pid != os.getpid()
        replies = []
        with can.Bus(interface="socketcan", channel=vcan_channel, fd=True, receive_own_messages=False) as bus:
            for index in range(count):
                fd = index % 2 == 1
                sent = can.Message(
                    arbitration_id=0x300 + 2 * index,
                    is_extended_id=False,
                    is_fd=fd,
                    bitrate_switch=fd,
                    data=bytes([index]) * (64 if fd else 8),
                )
                bus.send(sent)
                reply = bus.recv(timeout=20.0)
                assert reply is not None, f"no answer to frame {index} from process {peer_pid}"
                replies.append((sent, reply))
        assert peer.wait(timeout=30) == 0
        assert peer.stdout.read().split() == ["DONE", str(peer_pid)]
    finally:
        if peer.poll() is None:
            peer.kill()
    for sent, reply in replies:
        assert reply.arbitration_id == sent.arbitration_id + 1
        assert bytes(reply.data) == bytes(sent.data)
        assert (reply.is_fd, reply.bitrate_switch, reply.dlc) == (sent.is_fd, sent.bitrate_switch, sent.dlc)
    logged = capture.stop(expect=2 * count)
    assert len(logged) == 2 * count  # the bus (candump, a third process) saw both directions
