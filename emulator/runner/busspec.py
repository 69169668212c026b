"""`--bus SPEC` / `--io-bus SPEC`: which python-can bus the nodes use, and how to open it.

SPEC is `virtual[:CHANNEL]`, `local[:CHANNEL]` (this project's fast in-process bus, see
`emulator.runner.localbus`), `socketcan:IFACE`, `udp_multicast:GROUP` or any python-can `interface:channel`,
optionally followed by bus options `,KEY=VALUE` (python-can's own configuration keys): `bitrate` (nominal,
bit/s), `data_bitrate` (CAN FD data phase, bit/s), `fd` (1; the plant I/O frames are CAN FD, so 0 is
refused), or `profile=fd-1m-5m` (the real-hardware profile: CAN FD 1 Mbit/s arbitration, 5 Mbit/s data),
e.g. `pcan:PCAN_USBBUS1,profile=fd-1m-5m`. They are handed to `can.Bus` for every interface (SocketCAN
takes its bit timing from `ip link`, the virtual buses have none). Without `--bus`: python-can's own
configuration (`CAN_INTERFACE` / `CAN_CHANNEL`, `can.conf`, with its `bitrate`, `data_bitrate`, `fd`) if one
is set, else `socketcan:vcan0` if that interface exists, else `virtual`.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable
from dataclasses import dataclass, replace
from pathlib import Path

from emulator.errors import UsageError

#: interfaces on which each node is its own OS process (the others: threads of one process)
PROCESS_INTERFACES = ("socketcan", "udp_multicast")
DEFAULT_VIRTUAL_CHANNEL = "sbw"


#: named bus option sets (`,profile=NAME`)
PROFILES = {"fd-1m-5m": {"fd": True, "bitrate": 1_000_000, "data_bitrate": 5_000_000}}


@dataclass(frozen=True)
class BusSpec:
    """A python-can interface and channel. `fd` asks for CAN FD frames (the plant I/O needs them);
    `bitrate` / `data_bitrate` (bit/s, nominal / CAN FD data phase) are passed to `can.Bus` when given."""

    interface: str
    channel: str
    fd: bool = True
    bitrate: int | None = None
    data_bitrate: int | None = None

    def __str__(self) -> str:
        options = "".join(
            f",{key}={value}"
            for key, value in (("bitrate", self.bitrate), ("data_bitrate", self.data_bitrate))
            if value is not None
        )
        return f"{self.interface}:{self.channel}{options}"

    def bus_options(self) -> dict:
        """The keyword arguments of `can.Bus` beyond interface and channel."""
        out: dict = {"fd": self.fd}
        if self.bitrate is not None:
            out["bitrate"] = self.bitrate
        if self.data_bitrate is not None:
            out["data_bitrate"] = self.data_bitrate
        return out

    @property
    def multiprocess(self) -> bool:
        """True where every node runs as its own OS process."""
        return self.interface in PROCESS_INTERFACES

    def with_channel(self, channel: str) -> BusSpec:
        return replace(self, channel=channel)

    def open(
        self,
        *,
        receive_ids: Iterable[int] | None = None,
        bench_ids: Iterable[int] | None = None,
        receive_own_messages: bool = False,
        defer_wake: bool = False,
        poll_s: float | None = None,
    ):
        """Open the python-can bus. Raises UsageError with one line if the interface is unusable.

        `receive_ids`: the standard frame IDs the node consumes; the bus delivers nothing else, filtered as
        early as the interface allows (SocketCAN: kernel acceptance filters; udp_multicast: the node joins
        only those messages' groups; local/virtual: before the frame is queued or copied; any other
        interface: python-can's `can_filters`). None (the recorder, gateways): every frame.
        `bench_ids`: every frame ID of the DBC, for the udp_multicast layout (loaded from dbc/ if not given).
        `defer_wake`, `poll_s`: when the `local` bus wakes a receiver (`emulator.runner.localbus`); the
        other interfaces wake a receiver at every frame and ignore them.
        """
        import can

        ids = None if receive_ids is None else sorted(set(receive_ids))
        kwargs: dict = {
            "interface": self.interface,
            "channel": self.channel,
            "receive_own_messages": receive_own_messages,
            **self.bus_options(),
        }
        if ids is not None and self.interface not in ("local", "virtual", "udp_multicast"):
            # extended=False: the kernel (socketcan) also matches the EFF flag, so 29-bit frames never pass
            kwargs["can_filters"] = [{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in ids]
        try:
            if self.interface == "local":
                from emulator.runner.localbus import LocalBus

                return LocalBus(
                    self.channel,
                    receive_own_messages=receive_own_messages,
                    receive_ids=ids,
                    defer_wake=defer_wake,
                    poll_s=poll_s,
                )
            if self.interface == "virtual":
                from emulator.runner.virtualbus import FilteredVirtualBus

                # rx_queue_size 0: unbounded, a full queue would block the sender
                return FilteredVirtualBus(
                    self.channel, receive_ids=ids, rx_queue_size=0, receive_own_messages=receive_own_messages
                )
            if self.interface == "udp_multicast":
                from emulator.runner.udpbus import LayoutUdpMulticastBus

                udp = LayoutUdpMulticastBus(
                    self.channel,
                    bench_ids=bench_ids,
                    receive_ids=ids,
                    fd=self.fd,
                    receive_own_messages=receive_own_messages,
                )
                if ids is None:  # the recorder takes the whole bench at the lowest priority: room to lag
                    _enlarge_receive_buffer(udp)
                return udp
            opened = can.Bus(**kwargs)
            if ids is not None and self.interface == "socketcan":
                _drop_frames_from_before_the_filter(opened)
            if ids is None and self.interface == "socketcan":
                _enlarge_receive_buffer(opened)
            return opened
        except (can.CanError, OSError, ValueError, ImportError) as exc:
            raise UsageError(f"cannot open bus {self}: {exc}") from None


def _drop_frames_from_before_the_filter(bus) -> int:
    """python-can binds a SocketCAN socket first and sets its acceptance filters after, so frames that came
    in between (a flood of foreign frames in the VM test brought a dozen) wait in its queue: a node reads
    nothing before it reports ready, so they are dropped here, once, and never reach its logic."""
    dropped = 0
    while bus.recv(timeout=0) is not None:
        dropped += 1
    return dropped


#: receive buffer of a socket that takes every frame (recorder, gateways), bytes: the kernel's default
#: (net.core.rmem_default, 212,992 B) holds about 250 CAN frames (each skb's truesize ~850 B on vcan), i.e.
#: 6 ms of the two-rate bench's 40,000 io frames per simulated s; a pause of the reading process longer
#: than that (a garbage collection under the test VM's TCG) dropped frames from can.log. 16 MiB: ~0.4 s.
WIDE_RECEIVE_BUFFER_BYTES = 16 << 20


def _enlarge_receive_buffer(bus) -> int:
    """Asks for `WIDE_RECEIVE_BUFFER_BYTES` of receive buffer on a SocketCAN or udp_multicast bus's socket:
    SO_RCVBUFFORCE where the process may (CAP_NET_ADMIN: root in the test VM or in scripts/netns-run),
    else SO_RCVBUF (capped by net.core.rmem_max). Returns the size the kernel granted (it reports double
    the request, its bookkeeping), 0 where the bus has no socket to ask.

    On udp_multicast the default (net.core.rmem_default, 208 KiB) held about 90 of the bench's datagrams,
    nine ticks: a recorder starved for longer (it runs at nice 10 below SCHED_FIFO nodes) lost the rest,
    0.2-0.7 % of a 20 s realtime run's frames in bursts of ten ticks, measured before this."""
    import socket

    sock = getattr(bus, "socket", None) or getattr(getattr(bus, "_multicast", None), "_socket", None)
    if sock is None:
        return 0
    force = getattr(socket, "SO_RCVBUFFORCE", None)
    try:
        if force is None:
            raise PermissionError
        sock.setsockopt(socket.SOL_SOCKET, force, WIDE_RECEIVE_BUFFER_BYTES)
    except PermissionError:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, WIDE_RECEIVE_BUFFER_BYTES)
    return int(sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF))


def _warn_if_multicast_can_leave() -> None:
    """udp_multicast frames go out through every interface that has a multicast route: say so once when
    this process is not in a network namespace of its own (lo only), e.g. `scripts/netns-run`."""
    import socket

    others = [name for _, name in socket.if_nameindex() if name != "lo"]  # this process's namespace
    if others:
        sys.stderr.write(
            f"sbw-hil: warning: udp_multicast traffic can leave this machine through "
            f"{', '.join(sorted(others))}; run the bench inside a private network namespace "
            "(scripts/netns-run -- sbw-hil run ...)\n"
        )


def _interface_exists(name: str) -> bool:
    return Path("/sys/class/net", name).exists()


def _bit_rate(spec: str, key: str, text: str) -> int:
    try:
        value = int(float(text))
    except ValueError:
        value = 0
    if value <= 0:
        raise UsageError(f"--bus {spec}: {key} must be a positive number of bit/s, not {text!r}")
    return value


def _options(spec: str, items: list[str]) -> dict:
    """The `,KEY=VALUE` bus options of SPEC as BusSpec fields."""
    out: dict = {}
    for item in items:
        key, sep, value = (part.strip() for part in item.partition("="))
        if not sep or not value:
            raise UsageError(f"--bus {spec}: option {item!r} is not KEY=VALUE")
        if key == "profile":
            if value not in PROFILES:
                raise UsageError(f"--bus {spec}: unknown profile {value!r}; known: {', '.join(PROFILES)}")
            out.update(PROFILES[value])
        elif key in ("bitrate", "data_bitrate"):
            out[key] = _bit_rate(spec, key, value)
        elif key == "fd":
            if value.lower() not in ("1", "true", "yes", "on"):
                raise UsageError(
                    f"--bus {spec}: the plant I/O frames are CAN FD (16 bytes), so the bus needs fd=1"
                )
            out["fd"] = True
        else:
            raise UsageError(f"--bus {spec}: unknown option {key!r} (bitrate, data_bitrate, fd, profile)")
    return out


def parse(spec: str | None) -> BusSpec:
    """Parse `--bus`; None means the default resolution described in the module docstring."""
    if spec is None:
        return default()
    spec = spec.strip()
    if not spec:
        raise UsageError("--bus must not be empty")
    head, *option_items = spec.split(",")
    options = _options(spec, option_items)
    return replace(_parse_bus(spec, head), **options)


def _parse_bus(spec: str, head: str) -> BusSpec:
    interface, _, channel = head.partition(":")
    interface = interface.strip()
    channel = channel.strip()
    if interface in ("virtual", "local"):
        return BusSpec(interface, channel or DEFAULT_VIRTUAL_CHANNEL)
    if interface == "socketcan":
        if not channel:
            raise UsageError("--bus socketcan needs an interface, e.g. socketcan:vcan0")
        if not _interface_exists(channel):
            raise UsageError(
                f"--bus {spec}: no network interface '{channel}' "
                f"(create it: modprobe vcan; ip link add dev {channel} type vcan; "
                f"ip link set up {channel})"
            )
        return BusSpec("socketcan", channel)
    if interface == "udp_multicast":
        if not channel:
            raise UsageError("--bus udp_multicast needs a group, e.g. udp_multicast:239.74.163.2")
        _warn_if_multicast_can_leave()
        return BusSpec("udp_multicast", channel)
    import can

    if interface not in can.VALID_INTERFACES:
        raise UsageError(
            f"--bus {spec}: unknown interface '{interface}'; use virtual[:CHANNEL], "
            f"local[:CHANNEL], socketcan:IFACE, udp_multicast:GROUP or one of python-can's "
            f"interfaces"
        )
    if not channel:
        raise UsageError(f"--bus {spec}: give a channel as {interface}:CHANNEL")
    return BusSpec(interface, channel)


def default() -> BusSpec:
    interface = os.environ.get("CAN_INTERFACE")
    channel = os.environ.get("CAN_CHANNEL")
    config: dict = {}
    if interface is None:
        try:
            import can.util

            config = can.util.load_config()
            interface = config.get("interface")
            channel = channel or config.get("channel")
        except Exception:  # python-can finds no configuration: fall through to the defaults
            interface = None
    if interface:
        options = "".join(f",{key}={config[key]}" for key in ("bitrate", "data_bitrate") if config.get(key))
        return parse(f"{interface}:{channel or ''}{options}")
    if _interface_exists("vcan0"):
        return BusSpec("socketcan", "vcan0")
    return BusSpec("virtual", DEFAULT_VIRTUAL_CHANNEL)
