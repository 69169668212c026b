"""Segments for frame faults: the victim of a frame-fault rule (the sender of the targeted message) runs on
a segment of its own, and the injector's gateway forwards that segment to the bus through the rules."""

from __future__ import annotations

from dataclasses import replace

from emulator.errors import UsageError
from emulator.protocol.bench import DBC_NODE_OF
from emulator.runner.busspec import BusSpec
from emulator.scenario import Scenario


def segment_nodes(scenario: Scenario, two_buses: bool = False) -> set[str]:
    """Nodes whose frames a frame-fault rule targets: each is started on its own segment of the control
    bus. With an io bus of its own, a rule on an io message is refused (the gateway sits on the control
    bus; on one bus both segments share it)."""
    from emulator.protocol import Protocol

    proto = None
    out: set[str] = set()
    for fault in scenario.faults:
        if fault.is_frame_fault and fault.message is not None:
            proto = proto or Protocol.load()
            if two_buses and proto.segment(fault.message) == "io":
                raise UsageError(
                    f"frame fault on {fault.message}: with --io-bus, frame faults act on the control bus "
                    "only; run io frame faults on one bus"
                )
            sender = proto.sender_of(fault.message)
            out.update(n for n, dbc in DBC_NODE_OF.items() if dbc == sender)
    return out


def segment_channel(main: BusSpec, node: str) -> BusSpec:
    return main.with_channel(f"{main.channel}-{node}")


def process_segments(scenario: Scenario, bus: BusSpec, io_bus: BusSpec | None = None) -> dict[str, BusSpec]:
    """The own segment of each node a frame-fault rule targets, on a process bus.

    socketcan: the next free vcan devices after the main one, in node-name order (vcan0 -> vcan1, vcan2,
    ...; with `--io-bus socketcan:vcan1` the io bus takes vcan1, so the first segment is vcan2); they must
    exist (one clear line saying how to create them otherwise). udp_multicast: the next free IPv4 groups
    (239.74.163.2 -> 239.74.163.3, ...). The injector's own gateway forwards each segment to the bus."""
    victims = sorted(segment_nodes(scenario, two_buses=io_bus is not None))
    if not victims:
        return {}
    from emulator.runner import busspec

    taken = {bus.channel} | ({io_bus.channel} if io_bus is not None else set())
    if bus.interface == "socketcan":
        stem = bus.channel.rstrip("0123456789")
        digits = bus.channel[len(stem) :]
        if not digits:
            raise UsageError(
                f"frame faults on --bus {bus}: the victim's segment is the next vcan device, "
                f"so the main one must end in a number (e.g. vcan0)"
            )
        channels = (f"{stem}{n}" for n in range(int(digits) + 1, int(digits) + 1000))
        out = {}
        for node in victims:
            channel = next(c for c in channels if c not in taken)
            try:
                segment = busspec.parse(f"socketcan:{channel}")
            except UsageError as exc:
                raise UsageError(f"frame faults put {node} on its own segment {channel}: {exc}") from None
            out[node] = replace(segment, fd=bus.fd, bitrate=bus.bitrate, data_bitrate=bus.data_bitrate)
        return out
    if bus.interface == "udp_multicast":
        import ipaddress

        try:
            group = ipaddress.IPv4Address(bus.channel)
        except ValueError:
            raise UsageError(f"frame faults on --bus {bus}: give an IPv4 multicast group") from None
        groups = (str(group + n) for n in range(1, 1000))
        return {node: bus.with_channel(next(g for g in groups if g not in taken)) for node in victims}
    raise UsageError(f"frame faults need the injector's gateway between segments; not on {bus.interface}")
