"""`udp_multicast` with one IPv4 multicast group per message: the kernel delivers to a node only what it joined.

python-can's `UdpMulticastBus` carries everything on one group, so every node process is woken for, and
unpacks, every frame of the bench (ten frames per tick x five receivers). `LayoutUdpMulticastBus` is that
bus (same socket set-up, same msgpack wire format, same receive path) with a transport layout on top:

- the bench group G (`--bus udp_multicast:G`, IPv4) stays the bus's base group;
- the message with the i-th smallest frame ID of the DBC (i = 0, 1, ...) travels on group G + 256 (i + 1)
  (239.74.163.2: SUP_MotorCmd on 239.74.164.2, ECU1_Duty on 239.74.165.2, ...); every other frame (an ID the
  DBC does not define, an extended ID) on G itself;
- a bus opened with `receive_ids` joins only the groups of those IDs and leaves G, so the kernel drops the
  rest before any process sees it; a bus without `receive_ids` (the recorder, a gateway, `candump`-like
  tools) joins G and every message group and sees everything, foreign frames included.

A victim's own segment (frame faults) is the next group G + 1 with its own layout (G + 1 + 256 (i + 1)),
so segments never share a group while there are fewer than 256 of them. Linux limits the groups one socket
may join (`net.ipv4.igmp_max_memberships`, 20 by default): the DBC's 17 messages plus G fit.

A plain python-can `udp_multicast` bus on G (a user's own tool) keeps Linux's default IP_MULTICAST_ALL = 1:
it gets the datagrams of every group joined by any socket on the host, i.e. the whole bench, and what it
sends travels on G, where the recorder logs it and no filtered node sees it. A plain bus cannot reach a
filtered node; `interface="sbw_udp_multicast"` (this class, a python-can plugin) sends like the bench does.
"""

from __future__ import annotations

import ipaddress
import socket
from collections.abc import Iterable

import can
from can.interfaces.udp_multicast import UdpMulticastBus
from can.interfaces.udp_multicast.utils import pack_message

#: address distance between the groups of two consecutive messages
GROUP_STRIDE = 256
IP_MULTICAST_ALL = 49  # Linux <linux/in.h>; not exported by Python's socket module


def message_groups(base: str, bench_ids: Iterable[int]) -> dict[int, str]:
    """Frame ID -> multicast group of its message, for the bench group `base` (see the module docstring)."""
    group = ipaddress.IPv4Address(base)
    out = {}
    for index, frame_id in enumerate(sorted(set(bench_ids))):
        address = group + GROUP_STRIDE * (index + 1)
        if not address.is_multicast:
            raise ValueError(f"group {base}: the message groups run past the multicast range at {address}")
        out[frame_id] = str(address)
    return out


class LayoutUdpMulticastBus(UdpMulticastBus):
    """python-can's udp_multicast bus with one group per message (module docstring). IPv4 groups only."""

    def __init__(
        self,
        channel: str = UdpMulticastBus.DEFAULT_GROUP_IPv4,
        port: int = 43113,
        *,
        bench_ids: Iterable[int] | None = None,
        receive_ids: Iterable[int] | None = None,
        **kwargs,
    ) -> None:
        super().__init__(channel, port=port, **kwargs)
        self._port = port
        self._base = str(channel)
        if bench_ids is None:  # opened by name through python-can (the plugin): the repo's DBC
            from emulator.protocol import Protocol

            bench_ids = [spec.frame_id for spec in Protocol.load().specs()]
        self._groups = message_groups(self._base, bench_ids)
        sock = self._multicast._socket
        if sock.family != socket.AF_INET:
            raise ValueError(f"udp_multicast group {channel}: the per-message layout needs an IPv4 group")
        # every socket is bound to the same port on INADDR_ANY: without this, Linux delivers the datagrams of
        # every group joined by *any* socket on the host, which would undo the layout
        sock.setsockopt(socket.IPPROTO_IP, IP_MULTICAST_ALL, 0)
        wanted = (
            set(self._groups.values())
            if receive_ids is None
            else {self._groups[i] for i in receive_ids if i in self._groups}
        )
        for group in sorted(wanted):
            self._membership(socket.IP_ADD_MEMBERSHIP, group)
        if receive_ids is not None:
            self._membership(socket.IP_DROP_MEMBERSHIP, self._base)
        self.joined_groups = len(wanted) + (receive_ids is None)
        self.channel_info = f"udp_multicast {channel}, {self.joined_groups} group(s) joined"

    def _membership(self, option: int, group: str) -> None:
        request = socket.inet_aton(group) + socket.inet_aton("0.0.0.0")
        try:
            self._multicast._socket.setsockopt(socket.IPPROTO_IP, option, request)
        except OSError as exc:
            raise can.CanInitializationError(
                f"cannot join multicast group {group} ({exc}; the layout needs one group per message: "
                f"raise net.ipv4.igmp_max_memberships if the limit is hit)"
            ) from None

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        group = None if msg.is_extended_id else self._groups.get(msg.arbitration_id)
        try:
            self._multicast._socket.sendto(pack_message(msg), (group or self._base, self._port))
        except OSError as exc:
            raise can.CanOperationError(f"udp_multicast send failed: {exc}") from exc
