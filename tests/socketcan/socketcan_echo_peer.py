"""A second OS process on a SocketCAN channel: answers each frame with arbitration_id + 1, same data.

Usage: python socketcan_echo_peer.py CHANNEL COUNT. Prints "READY <pid>" once its socket is bound,
answers COUNT frames, prints "DONE <pid>" and exits; exits 3 if a frame does not come within 30 s.
Imports only python-can, without its MF4 support (no asammdf, pandas, numpy: inside the TCG VM every
import over 9p costs seconds).
"""

import os
import sys

from emulator.nodes.canlog import skip_mf4_support

skip_mf4_support([])  # python-can would import asammdf and pandas: 52 s in the TCG VM (measured)
import can  # noqa: E402


def main() -> int:
    channel, count = sys.argv[1], int(sys.argv[2])
    with can.Bus(interface="socketcan", channel=channel, fd=True, receive_own_messages=False) as bus:
        print(f"READY {os.getpid()}", flush=True)
        for _ in range(count):
            msg = bus.recv(timeout=30.0)
            if msg is None:
                print("TIMEOUT", flush=True)
                return 3
            bus.send(
                can.Message(
                    arbitration_id=msg.arbitration_id + 1,
                    is_extended_id=msg.is_extended_id,
                    data=msg.data,
                    is_fd=msg.is_fd,
                    bitrate_switch=msg.bitrate_switch,
                )
            )
    print(f"DONE {os.getpid()}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
