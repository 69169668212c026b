"""The protocol layer: DBC loading (cantools), the fast codec, AUTOSAR E2E P01 (and helpers for stand-in nodes), ticks, bus load.

    from emulator.protocol import Protocol
    proto = Protocol.load()                 # every dbc/*.dbc, strict
    tx = proto.sender("ECU1_Duty")          # counter + CRC on send
    rx = proto.receiver("SUP_MotorCmd")     # P01 check + state machine + timeout + counts

No module here imports python-can or scipy; cantools (which itself imports python-can) is imported by
`Protocol.load` only.
"""

from emulator.protocol.busload import (
    BusConfig,
    ScheduledMessage,
    bus_load,
    classical_frame_bits,
    fd_frame_bits,
    frame_time_s,
)
from emulator.protocol.codec import FastCodec, SignalLayout
from emulator.protocol.database import PROTECTED_SENDERS, SEGMENTS, MessageSpec, Protocol, default_dbc_dir
from emulator.protocol.e2e import (
    E2EConfig,
    E2EState,
    E2EStateMachine,
    P01Checker,
    P01Status,
    p01_crc_ok,
    p01_protect,
)
from emulator.protocol.e2e_helpers import E2EBus, e2e_bus, e2e_modifier
from emulator.protocol.endpoints import E2EFields, Receiver, RxResult, Sender
from emulator.protocol.errors import (
    DbcError,
    FrameLengthError,
    ProtocolError,
    SignalRangeError,
    SignalSetError,
    UnknownMessageError,
)
from emulator.protocol.ticks import TICK_BITS, truncate_tick, unwrap_tick

__all__ = [
    "BusConfig",
    "DbcError",
    "E2EBus",
    "E2EConfig",
    "E2EFields",
    "E2EState",
    "E2EStateMachine",
    "FastCodec",
    "FrameLengthError",
    "MessageSpec",
    "P01Checker",
    "P01Status",
    "PROTECTED_SENDERS",
    "Protocol",
    "ProtocolError",
    "Receiver",
    "RxResult",
    "SEGMENTS",
    "ScheduledMessage",
    "Sender",
    "SignalLayout",
    "SignalRangeError",
    "SignalSetError",
    "TICK_BITS",
    "UnknownMessageError",
    "bus_load",
    "classical_frame_bits",
    "default_dbc_dir",
    "e2e_bus",
    "e2e_modifier",
    "fd_frame_bits",
    "frame_time_s",
    "p01_crc_ok",
    "p01_protect",
    "truncate_tick",
    "unwrap_tick",
]
