#!/usr/bin/env python3
"""Microseconds of CPU per received frame on udp_multicast: python-can's receive path against the bench's.

    scripts/bench_udp_receive.py [--frames 200] [--repeats 15]

Runs itself inside a private network namespace (scripts/netns-run: multicast never leaves the machine).
One sender and two receivers on the bench group: python-can's `UdpMulticastBus` and the bench's
`LayoutUdpMulticastBus` (emulator.runner.udpbus: the same socket set-up, its `_recv_internal` folded into one
function). Per repeat the sender queues `--frames` frames of the bench's ten messages (round robin, each on its
own group, so both receivers get every one), then each receiver takes them all with `bus.recv(timeout=0)`:
the thread CPU per frame of that loop (the frames already queued: select, recvmsg, unpack, can.Message, and
python-can's `BusABC.recv`, no waiting). Prints the medians over `--repeats` and their ratio; both
receivers must have got the same frames (arbitration ID, data, flags), or it exits 1.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
GROUP = "239.74.163.7"
PORT = 43119


def drain(bus, n: int) -> tuple[float, list[tuple]]:
    """Thread CPU (s) to receive n queued frames, and what they were."""
    got = []
    cpu0 = time.thread_time()
    while len(got) < n:
        msg = bus.recv(timeout=0.5)
        if msg is None:
            break
        got.append(msg)
    cpu = time.thread_time() - cpu0
    return cpu, [(m.arbitration_id, bytes(m.data), m.is_extended_id, m.is_fd, m.dlc) for m in got]


def measure(frames: int, repeats: int) -> int:
    sys.path.insert(0, str(REPO))
    import can
    from can.interfaces.udp_multicast import UdpMulticastBus

    from emulator.protocol import Protocol
    from emulator.runner.udpbus import LayoutUdpMulticastBus

    specs = Protocol.load().specs()
    ids = [spec.frame_id for spec in specs]
    lengths = {spec.frame_id: spec.length for spec in specs}
    sender = LayoutUdpMulticastBus(GROUP, port=PORT, bench_ids=ids)
    plain = UdpMulticastBus(GROUP, port=PORT)  # IP_MULTICAST_ALL: every group joined on the host
    lean = LayoutUdpMulticastBus(GROUP, port=PORT, bench_ids=ids)  # joins every message group
    messages = [
        can.Message(
            arbitration_id=i, data=bytes(range(lengths[i])), is_extended_id=False, is_fd=lengths[i] > 8
        )
        for i in ids[:10]
    ]
    per_frame = {"python-can UdpMulticastBus": [], "LayoutUdpMulticastBus": []}
    try:
        for _ in range(repeats):
            for index in range(frames):
                sender.send(messages[index % len(messages)])
            time.sleep(0.05)
            cpu_plain, got_plain = drain(plain, frames)
            cpu_lean, got_lean = drain(lean, frames)
            if got_plain != got_lean or len(got_lean) != frames:
                print(
                    f"bench_udp_receive: the receivers differ ({len(got_plain)} / {len(got_lean)} of {frames})",
                    file=sys.stderr,
                )
                return 1
            per_frame["python-can UdpMulticastBus"].append(1e6 * cpu_plain / frames)
            per_frame["LayoutUdpMulticastBus"].append(1e6 * cpu_lean / frames)
    finally:
        for bus in (sender, plain, lean):
            bus.shutdown()
    medians = {name: statistics.median(v) for name, v in per_frame.items()}
    print(
        f"# udp_multicast receive, {frames} queued frames x {repeats} repeats (median thread CPU per frame)"
    )
    print("")
    print("| receive path | us per frame |")
    print("|---|---|")
    for name, value in medians.items():
        print(f"| {name} | {value:.2f} |")
    ratio = medians["LayoutUdpMulticastBus"] / medians["python-can UdpMulticastBus"]
    print("")
    print(f"ratio bench / python-can: {ratio:.2f}")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200, help="frames queued per repeat (default 200)")
    parser.add_argument("--repeats", type=int, default=15, help="repeats (default 15)")
    args = parser.parse_args()
    if os.environ.get("NETNS_RUN") != "1":
        argv = [str(REPO / "scripts" / "netns-run"), "--", sys.executable, __file__, *sys.argv[1:]]
        return subprocess.call(argv)
    return measure(args.frames, args.repeats)


if __name__ == "__main__":
    sys.exit(main())
