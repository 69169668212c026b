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

    def open(self, *, receive_own_messages: bool = False):
        """Open the python-can bus. Raises UsageError with one line if the interface is unusable."""
        import can

        kwargs: dict = {
            "interface": self.interface,
            "channel": self.channel,
            "receive_own_messages": receive_own_messages,
            **self.bus_options(),
        }
        if self.interface == "virtual":
            kwargs["rx_queue_size"] = 0  # unbounded: a full queue would block the sender
        try:
            if self.interface == "local":
                from emulator.runner.localbus import LocalBus

                return LocalBus(self.channel, receive_own_messages=receive_own_messages)
            bus = can.Bus(**kwargs)
        except (can.CanError, OSError, ValueError, ImportError) as exc:
            raise UsageError(f"cannot open bus {self}: {exc}") from None
        if self.interface == "udp_multicast":
            _only_own_group(bus)
        return bus


IP_MULTICAST_ALL = 49  # Linux <linux/in.h>; not exported by Python's socket module


def _only_own_group(bus) -> None:
    """python-can binds every udp_multicast socket to the same port on INADDR_ANY, and Linux then delivers
    the datagrams of *every* group joined on the host (IP_MULTICAST_ALL defaults to 1): two groups (a
    victim's segment, another bench) would see each other's frames. Restrict the socket to its group."""
    import socket

    sock = getattr(getattr(bus, "_multicast", None), "_socket", None)
    if sock is not None and sock.family == socket.AF_INET:
        sock.setsockopt(socket.IPPROTO_IP, IP_MULTICAST_ALL, 0)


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
