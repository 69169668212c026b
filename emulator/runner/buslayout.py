"""Two buses: `--io-bus SPEC` carries the messages whose DBC attribute `SbwSegment` is `io` (the plant I/O
that emulates wiring: motor sensors, PWM duties, vehicle sensors, gate-fault command), `--bus` the rest
(the steer-by-wire network: supervisor command, ECU status, steering request, bench clock, heartbeats).

A node on two buses sees one bus object (`SegmentedBus`): `send` puts each frame on the bus of its
message's segment, `recv` returns the frames of both, read by python-can's own `can.Notifier` into a
`can.BufferedReader`. Each frame keeps the channel it came from, so the recorder's `can.log` names the bus
(`vcan0` / `vcan1`). Without `--io-bus` a node opens `--bus` alone, exactly as before.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace
from typing import Any

from emulator.runner.busspec import BusSpec


@dataclass(frozen=True)
class BusLayout:
    """The bus(es) one node is on: `control` always, `io` when the io segment has a bus of its own."""

    control: BusSpec
    io: BusSpec | None = None

    def __str__(self) -> str:
        return str(self.control) if self.io is None else f"{self.control} + io {self.io}"

    @property
    def multiprocess(self) -> bool:
        return self.control.multiprocess

    def with_control(self, control: BusSpec) -> BusLayout:
        return replace(self, control=control)

    def open(
        self,
        proto=None,
        *,
        receive_ids: Iterable[int] | None = None,
        bench_ids: Iterable[int] | None = None,
        receive_own_messages: bool = False,
        defer_wake: bool = False,
        poll_s: float | None = None,
    ):
        """One bus object for the node: the control bus itself, or a SegmentedBus over both.
        `receive_ids` / `bench_ids` / `defer_wake` / `poll_s`: as `BusSpec.open` (the same on both buses)."""
        ids = None if receive_ids is None else sorted(set(receive_ids))
        options: dict[str, Any] = {
            "receive_ids": ids,
            "bench_ids": bench_ids,
            "receive_own_messages": receive_own_messages,
            "defer_wake": defer_wake,
            "poll_s": poll_s,
        }
        if self.io is not None:  # SegmentedBus's reader threads, not the node, block in the buses' recv
            options["defer_wake"] = False
        control = self.control.open(**options)
        if self.io is None:
            return control
        try:
            io = self.io.open(**options)
        except BaseException:
            control.shutdown()
            raise
        return SegmentedBus(control, io, io_frame_ids(proto), (self.control.channel, self.io.channel))


def io_frame_ids(proto=None) -> frozenset[int]:
    """Frame IDs of the messages whose SbwSegment is io."""
    if proto is None:
        from emulator.protocol import Protocol

        proto = Protocol.load()
    return frozenset(spec.frame_id for spec in proto.specs() if spec.segment == "io")


class _ChannelTag:
    """A can.Notifier listener: names the bus on a frame that came without a channel (udp_multicast), then
    hands it to the shared reader."""

    def __init__(self, reader, channel: str) -> None:
        self.reader = reader
        self.channel = channel

    def __call__(self, msg) -> None:
        if msg.channel is None:  # a fresh Message per receive on such buses: not shared with anyone
            msg.channel = self.channel
        self.reader.on_message_received(msg)


class SegmentedBus:
    """The control bus and the io bus of one node as one python-can-like bus (send, recv, shutdown).
    `channels`: the names of the two buses, for frames whose interface does not say where they came from."""

    def __init__(
        self, control, io, io_ids: frozenset[int], channels: tuple[str, str] = ("control", "io")
    ) -> None:
        import can

        self.control = control
        self.io = io
        self.io_ids = io_ids
        self._reader = can.BufferedReader()
        self._notifiers = [
            can.Notifier(bus, [_ChannelTag(self._reader, channel)], timeout=0.05)
            for bus, channel in zip((control, io), channels)
        ]
        self.channel_info = f"{control.channel_info} + io {io.channel_info}"

    def send(self, msg, timeout: float | None = None) -> None:
        bus = self.io if msg.arbitration_id in self.io_ids and not msg.is_extended_id else self.control
        bus.send(msg, timeout)

    def recv(self, timeout: float | None = None):
        return self._reader.get_message(timeout=0.5 if timeout is None else timeout)

    def set_filters(self, filters=None) -> None:
        self.control.set_filters(filters)
        self.io.set_filters(filters)

    def shutdown(self) -> None:
        for notifier in self._notifiers:
            notifier.stop()
        self.control.shutdown()
        self.io.shutdown()
