"""candump `-L` log lines (can-utils' log format), written by the recorder and read back by tests and tools.

    (1700000000.123456) vcan0 123#DEADBEEF          classical CAN, 11-bit ID (3 hex digits)
    (1700000000.123456) vcan0 12345678#DEADBEEF     29-bit ID (8 hex digits)
    (1700000000.123456) vcan0 123##1DEADBEEF...     CAN FD: one hex flag digit (1 = BRS, 2 = ESI), then data
    (1700000000.123456) vcan0 123#R                 remote frame (R, optionally followed by the DLC)

Data is upper-case hex, two digits per byte, no separators, as candump prints it; `cantools decode`
reads both the classical and the CAN FD form (tested).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from emulator.protocol.errors import ProtocolError

CANFD_BRS = 0x1
CANFD_ESI = 0x2

_LINE = re.compile(
    r"^\((?P<ts>\d+\.\d+)\)\s+(?P<channel>\S+)\s+(?P<id>[0-9A-Fa-f]{3}|[0-9A-Fa-f]{8})"
    r"(?:(?P<fd>##(?P<flags>[0-9A-Fa-f]))|#)(?P<data>(?:[0-9A-Fa-f]{2})*|R\d*)\s*$"
)


class CandumpFormatError(ProtocolError, ValueError):
    """A line that is not a candump -L frame line."""

    kind = "log"


@dataclass(frozen=True)
class LogFrame:
    """One frame of a candump -L log."""

    timestamp_s: float
    channel: str
    frame_id: int
    data: bytes
    is_extended: bool = False
    is_fd: bool = False
    bitrate_switch: bool = False
    error_state_indicator: bool = False
    is_remote: bool = False


def format_line(
    timestamp_s: float,
    channel: str,
    frame_id: int,
    data: bytes,
    *,
    is_fd: bool = False,
    bitrate_switch: bool = True,
    error_state_indicator: bool = False,
    is_extended: bool | None = None,
) -> str:
    """One candump -L line (no newline). `is_extended` defaults to frame_id > 0x7FF."""
    if is_extended is None:
        is_extended = frame_id > 0x7FF
    if not 0 <= frame_id <= (0x1FFFFFFF if is_extended else 0x7FF):
        raise CandumpFormatError(
            f"frame ID 0x{frame_id:X} does not fit a {'29' if is_extended else '11'}-bit ID"
        )
    ident = f"{frame_id:08X}" if is_extended else f"{frame_id:03X}"
    payload = bytes(data).hex().upper()
    if is_fd:
        flags = (CANFD_BRS if bitrate_switch else 0) | (CANFD_ESI if error_state_indicator else 0)
        return f"({timestamp_s:.6f}) {channel} {ident}##{flags:X}{payload}"
    if len(data) > 8:
        raise CandumpFormatError(f"a classical CAN frame has at most 8 bytes, not {len(data)}")
    return f"({timestamp_s:.6f}) {channel} {ident}#{payload}"


def parse_line(line: str) -> LogFrame:
    """The frame of one candump -L line; `CandumpFormatError` for anything else."""
    match = _LINE.match(line.strip())
    if match is None:
        raise CandumpFormatError(f"not a candump -L frame line: {line.strip()[:80]!r}")
    ident = match.group("id")
    data_text = match.group("data")
    is_fd = match.group("fd") is not None
    flags = int(match.group("flags"), 16) if is_fd else 0
    is_remote = data_text.startswith("R")
    if is_remote and is_fd:
        raise CandumpFormatError("CAN FD has no remote frames")
    data = b"" if is_remote else bytes.fromhex(data_text)
    if not is_fd and len(data) > 8:
        raise CandumpFormatError(f"a classical CAN frame has at most 8 bytes, not {len(data)}")
    return LogFrame(
        timestamp_s=float(match.group("ts")),
        channel=match.group("channel"),
        frame_id=int(ident, 16),
        data=data,
        is_extended=len(ident) == 8,
        is_fd=is_fd,
        bitrate_switch=bool(flags & CANFD_BRS),
        error_state_indicator=bool(flags & CANFD_ESI),
        is_remote=is_remote,
    )
