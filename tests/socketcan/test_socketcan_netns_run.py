"""scripts/netns-run: a private network namespace where IPv4 multicast loops on lo (udp_multicast).

Marked vm_host: it needs no vcan, it runs on the host (as root; skipped otherwise, with the reason).
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

NETNS_RUN = Path(__file__).resolve().parents[2] / "scripts" / "netns-run"

pytestmark = pytest.mark.vm_host

MULTICAST_ROUND_TRIP = """
import socket, struct
group, port = "239.74.163.2", 43113
rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
rx.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
rx.bind(("", port))
rx.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, struct.pack("4s4s", socket.inet_aton(group), socket.inet_aton("0.0.0.0")))
rx.settimeout(5)
tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)
tx.sendto(b"sbw-hil", (group, port))
print(rx.recvfrom(64)[0].decode())
"""


@pytest.fixture(autouse=True)
def _root_only():
    if os.geteuid() != 0:
        pytest.skip("netns-run needs root (unshare --net)")


def test_namespace_has_only_lo_and_routes_multicast_to_it():
    links = subprocess.run([str(NETNS_RUN), "--", "ip", "-o", "link", "show"], capture_output=True, text=True)
    assert links.returncode == 0, links.stderr
    assert [line.split(":")[1].strip() for line in links.stdout.splitlines()] == ["lo"]
    route = subprocess.run(
        [str(NETNS_RUN), "--", "ip", "route", "get", "239.1.2.3"], capture_output=True, text=True
    )
    assert " dev lo " in route.stdout, route.stdout + route.stderr


def test_multicast_datagram_loops_back_inside_and_status_passes_through():
    done = subprocess.run(
        [str(NETNS_RUN), "--", sys.executable, "-c", MULTICAST_ROUND_TRIP],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert (done.returncode, done.stdout.strip()) == (0, "sbw-hil"), done.stderr
    status = subprocess.run([str(NETNS_RUN), "--", "sh", "-c", 'test "$NETNS_RUN" = 1 && exit 5'])
    assert status.returncode == 5
