"""E2E P01 for stand-in nodes built with python-can or cantools, not with this project's nodes.

A rest-bus node made with python-can's `bus.send_periodic` or cantools' `Tester` sends the same payload
again and again, which the bench's receivers reject (a frozen alive counter is REPEATED, a zero CRC is
WRONGCRC). These helpers put the next alive counter and the P01 CRC into every frame just before it goes out:

    import can
    from emulator.protocol import e2e_modifier

    msg = can.Message(arbitration_id=0x050, data=payload, is_fd=True, bitrate_switch=True)
    bus.send_periodic(msg, 0.001, modifier_callback=e2e_modifier("SUP_MotorCmd"))

    import cantools.tester
    from emulator.protocol import e2e_bus
    tester = cantools.tester.Tester(None, sup_only_db, e2e_bus(bus))   # every protected frame it sends

Counter 0, 1, ..., 14, 0, ... per message, CRC-8 SAE J1850 over the data ID (DBC attribute `E2EDataID`,
mode BOTH) and bytes 1..n-1, exactly as the bench's own senders do.
"""

from __future__ import annotations

from collections.abc import Callable

from emulator.protocol.e2e import COUNTER_MODULUS, p01_protect


def _data_id(message, proto) -> int:
    """The E2E data ID of `message` (a DBC message name, a frame ID or a cantools Message)."""
    if proto is None:
        from emulator.protocol.database import Protocol

        proto = Protocol.load()
    name = message if isinstance(message, str) else None
    if name is None:
        frame_id = message if isinstance(message, int) else message.frame_id
        name = proto.name_of(frame_id)
    data_id = proto.data_id(name)
    if data_id is None:
        raise ValueError(f"{name} carries no E2E protection (no E2EDataID in the DBC)")
    return data_id


def e2e_modifier(message, *, proto=None, first_counter: int = 0) -> Callable:
    """A `modifier_callback` for python-can's `send_periodic`: writes the next alive counter and the P01 CRC
    of `message` (name, frame ID or cantools Message) into the frame, in place, before each send."""
    data_id = _data_id(message, proto)
    state = {"counter": first_counter % COUNTER_MODULUS}

    def protect(msg) -> None:
        buffer = msg.data if isinstance(msg.data, bytearray) else bytearray(msg.data)
        p01_protect(buffer, data_id, state["counter"])
        msg.data = buffer
        state["counter"] = (state["counter"] + 1) % COUNTER_MODULUS

    return protect


class E2EBus:
    """A python-can bus whose `send` and `send_periodic` protect every frame of an E2E message (by frame
    ID, DBC attribute `E2EDataID`); other frames and every other bus method pass through unchanged. Give it
    to cantools' `Tester` (or to any rest-bus code) in place of the bus."""

    def __init__(self, bus, proto=None) -> None:
        if proto is None:
            from emulator.protocol.database import Protocol

            proto = Protocol.load()
        self.bus = bus
        self._proto = proto
        self._protected = {proto.frame_id(spec.name) for spec in proto.specs() if spec.e2e is not None}
        self._modifiers: dict[int, Callable] = {}

    def _modifier(self, msg) -> Callable | None:
        if msg.is_extended_id or msg.arbitration_id not in self._protected:
            return None
        modifier = self._modifiers.get(msg.arbitration_id)
        if modifier is None:
            modifier = self._modifiers[msg.arbitration_id] = e2e_modifier(
                msg.arbitration_id, proto=self._proto
            )
        return modifier

    def send(self, msg, timeout: float | None = None) -> None:
        modifier = self._modifier(msg)
        if modifier is not None:
            modifier(msg)
        self.bus.send(msg, timeout)

    def send_periodic(
        self,
        msgs,
        period: float,
        duration: float | None = None,
        store_task: bool = True,
        autostart: bool = True,
        modifier_callback: Callable | None = None,
    ):
        first = msgs[0] if isinstance(msgs, (list, tuple)) else msgs
        protect = self._modifier(first)
        if protect is not None and modifier_callback is not None:
            user = modifier_callback

            def both(msg) -> None:
                user(msg)
                protect(msg)

            modifier_callback = both
        elif protect is not None:
            modifier_callback = protect
        return self.bus.send_periodic(
            msgs, period, duration, store_task, autostart=autostart, modifier_callback=modifier_callback
        )

    def __getattr__(self, name):
        return getattr(self.bus, name)

    def __iter__(self):
        return iter(self.bus)


def e2e_bus(bus, proto=None) -> E2EBus:
    """`bus` with E2E P01 applied to every protected frame it sends (see E2EBus)."""
    return E2EBus(bus, proto)
