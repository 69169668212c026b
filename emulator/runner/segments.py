"""Segments for frame faults: the victim of a frame-fault rule (the sender of the targeted message) runs on
a segment of its own, and the injector's gateway forwards that segment to the bus through the rules."""

from __future__ import annotations

from emulator.errors import UsageError
from emulator.runner.busspec import BusSpec
from emulator.scenario import Scenario

DBC_NODE_OF = {"plant": "PLANT", "ecu1": "ECU1", "ecu2": "ECU2", "supervisor": "SUP", "injector": "FI"}


def segment_nodes(scenario: Scenario) -> set[str]:
    """Nodes whose frames a frame-fault rule targets: each is started on its own segment."""
    from emulator.protocol import Protocol

    proto = None
    out: set[str] = set()
    for fault in scenario.faults:
        if fault.is_frame_fault and fault.message is not None:
            proto = proto or Protocol.load()
            sender = proto.sender_of(fault.message)
            out.update(n for n, dbc in DBC_NODE_OF.items() if dbc == sender)
    return out


def segment_channel(main: BusSpec, node: str) -> BusSpec:
    return main.with_channel(f"{main.channel}-{node}")


def process_segments(scenario: Scenario, bus: BusSpec) -> dict[str, BusSpec]:
    """The own segment of each node a frame-fault rule targets, on a process bus.

    socketcan: the vcan devices after the main one, in node-name order (vcan0 -> vcan1, vcan2, ...); they
    must exist (one clear line saying how to create them otherwise). udp_multicast: the next IPv4 groups
    (239.74.163.2 -> 239.74.163.3, ...). The injector's own gateway forwards each segment to the bus."""
    victims = sorted(segment_nodes(scenario))
    if not victims:
        return {}
    from emulator.runner import busspec

    if bus.interface == "socketcan":
        stem = bus.channel.rstrip("0123456789")
        digits = bus.channel[len(stem) :]
        if not digits:
            raise UsageError(
                f"frame faults on --bus {bus}: the victim's segment is the next vcan device, "
                f"so the main one must end in a number (e.g. vcan0)"
            )
        out = {}
        for index, node in enumerate(victims, start=1):
            channel = f"{stem}{int(digits) + index}"
            try:
                out[node] = busspec.parse(f"socketcan:{channel}")
            except UsageError as exc:
                raise UsageError(f"frame faults put {node} on its own segment {channel}: {exc}") from None
        return out
    if bus.interface == "udp_multicast":
        import ipaddress

        try:
            group = ipaddress.IPv4Address(bus.channel)
        except ValueError:
            raise UsageError(f"frame faults on --bus {bus}: give an IPv4 multicast group") from None
        return {node: bus.with_channel(str(group + index)) for index, node in enumerate(victims, start=1)}
    raise UsageError(f"frame faults need the injector's gateway between segments; not on {bus.interface}")
