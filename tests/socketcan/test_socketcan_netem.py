"""tc netem on a vcan with echo=1: frames between two sockets on the device are delayed / lost.

With vcan's default echo=0 the CAN core hands local copies to the receivers before the qdisc, so a
qdisc does nothing; with echo=1 (scripts/vcan-vm loads vcan so) the driver loops frames back after
it. Latency is measured from just before send() to the kernel's receive timestamp of the frame.
"""

import shutil
import statistics
import subprocess
import time

import can
import pytest
from socketcan_support import vcan_state

DELAY_MS = 30.0
FRAMES = 20


def _latencies_ms(channel: str, count: int) -> list[float]:
    latencies = []
    with (
        can.Bus(interface="socketcan", channel=channel, fd=True, receive_own_messages=False) as receiver,
        can.Bus(interface="socketcan", channel=channel, fd=True) as sender,
    ):
        for index in range(count):
            sent_at = time.time()
            sender.send(can.Message(arbitration_id=0x300, data=bytes([index]), is_extended_id=False))
            message = receiver.recv(timeout=2.0)
            if message is None:
                break
            latencies.append((message.timestamp - sent_at) * 1e3)
    return latencies


@pytest.fixture
def echo_vcan(scratch_vcan):
    if shutil.which("tc") is None:
        pytest.skip("no tc (iproute2)")
    device = scratch_vcan("sbwnetem0")
    if not vcan_state(device).echo:
        pytest.skip("vcan loaded with echo=0 (netem cannot act): `modprobe -r vcan; modprobe vcan echo=1`")
    return device


def _netem(device: str, *args: str) -> None:
    done = subprocess.run(
        ["tc", "qdisc", "replace", "dev", device, "root", "netem", *args], capture_output=True, text=True
    )
    if done.returncode != 0:
        pytest.fail(f"tc netem {' '.join(args)} failed (sch_netem missing?): {done.stderr.strip()}")


def test_netem_delay_delays_every_frame_on_an_echo_vcan(echo_vcan):
    baseline = _latencies_ms(echo_vcan, FRAMES)
    _netem(echo_vcan, "delay", f"{DELAY_MS:g}ms")
    delayed = _latencies_ms(echo_vcan, FRAMES)
    assert len(baseline) == len(delayed) == FRAMES
    assert statistics.median(baseline) < 10.0  # no qdisc delay (TCG VM: ~1 ms)
    assert min(delayed) >= DELAY_MS - 1.0  # netem timer resolution, 1 ms slack
    assert statistics.median(delayed) < DELAY_MS + 20.0  # + scheduling of a slow TCG guest


def test_netem_loss_drops_every_frame_on_an_echo_vcan(echo_vcan):
    _netem(echo_vcan, "loss", "100%")
    assert _latencies_ms(echo_vcan, 3) == []
