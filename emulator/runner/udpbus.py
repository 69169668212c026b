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

Receiving: `_recv_internal` is python-can's own (select, recvmsg with the kernel's SO_TIMESTAMPNS stamp,
msgpack, a checked `can.Message`) in one function instead of three, the message built with positional
arguments instead of a dict update and keywords; the same messages, errors and timestamps
(tests/socketcan/test_socketcan_udp_layout.py). Kept because it was measured: 8.2 -> 5.6-5.7 us of CPU per
received frame (`scripts/bench_udp_receive.py`, this 2-vCPU VM), about 29 frames received per 1 ms tick
across the realtime bench's six processes.

A plain python-can `udp_multicast` bus on G (a user's own tool) keeps Linux's default IP_MULTICAST_ALL = 1:
it gets the datagrams of every group joined by any socket on the host, i.e. the whole bench, and what it
sends travels on G, where the recorder logs it and no filtered node sees it. A plain bus cannot reach a
filtered node; `interface="sbw_udp_multicast"` (this class, a python-can plugin) sends like the bench does.
"""

from __future__ import annotations

import ipaddress
import os
import select
import socket
import struct
import time
from collections.abc import Iterable

import can
import msgpack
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

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        """python-can's `UdpMulticastBus._recv_internal` with its `GeneralPurposeUdpMulticastBus.recv` and
        `unpack_message` folded in (module docstring): one frame or None after `timeout` s."""
        multicast = self._multicast
        sock = multicast._socket
        try:
            ready, _, _ = select.select((sock,), (), (), timeout)
        except OSError as exc:
            raise can.CanOperationError(f"Failed to wait for IP/UDP socket: {exc}") from exc
        if not ready:
            return None, False
        try:
            if multicast.timestamp_nanosecond:
                data, ancillary, _, _ = sock.recvmsg(
                    multicast.max_buffer, multicast.received_ancillary_buffer_size
                )
                if len(ancillary) != 1 or ancillary[0][0] != socket.SOL_SOCKET:
                    raise can.CanOperationError("received an unexpected control message with a datagram")
                seconds, nanoseconds = struct.unpack(multicast.received_timestamp_struct, ancillary[0][2])
                timestamp = seconds + nanoseconds * 1.0e-9
            else:  # no SO_TIMESTAMPNS on this OS: python-can falls back the same way (less exactly)
                data = sock.recv(multicast.max_buffer)
                timestamp = time.time()
        except OSError as exc:
            raise can.CanOperationError(f"Failed to receive from IP/UDP socket: {exc}") from exc
        try:
            f = msgpack.unpackb(data, raw=False)
            try:
                # can.Message(timestamp, arbitration_id, is_extended_id, is_remote_frame, is_error_frame,
                # channel, dlc, data, is_fd, is_rx, bitrate_switch, error_state_indicator, check)
                msg = can.Message(
                    timestamp,
                    f["arbitration_id"],
                    f["is_extended_id"],
                    f["is_remote_frame"],
                    f["is_error_frame"],
                    f["channel"],
                    f["dlc"],
                    f["data"],
                    f["is_fd"],
                    True,
                    f["bitrate_switch"],
                    f["error_state_indicator"],
                    True,
                )
            except KeyError:  # not python-can 4's full set of fields: its own (keyword) path
                f["timestamp"] = timestamp
                msg = can.Message(check=True, **f)
        except Exception as exc:  # a datagram that is no packed can.Message: python-can's error
            raise can.CanOperationError("could not unpack received message") from exc
        if msg.is_fd and self._can_protocol is not can.CanProtocol.CAN_FD:  # python-can's rule
            return None, False
        return msg, False

    def dropped_datagrams(self) -> int | None:
        """Datagrams the kernel dropped for this bus's socket so far (a full receive buffer), from the
        `drops` column of /proc/net/udp; None where that cannot be read (not Linux)."""
        try:
            inode = os.fstat(self._multicast._socket.fileno()).st_ino
            with open("/proc/net/udp", encoding="ascii") as table:
                for line in table:
                    fields = line.split()
                    if len(fields) > 12 and fields[9] == str(inode):
                        return int(fields[-1])
        except (OSError, ValueError):
            return None
        return None

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        group = None if msg.is_extended_id else self._groups.get(msg.arbitration_id)
        try:
            self._multicast._socket.sendto(pack_message(msg), (group or self._base, self._port))
        except OSError as exc:
            raise can.CanOperationError(f"udp_multicast send failed: {exc}") from exc
