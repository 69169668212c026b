"""Bits on the wire with worst-case bit stuffing, and the bus load a message schedule makes.

Classical CAN data frame (ISO 11898-1), n data bytes: the stuffed part is SOF, identifier, RTR, IDE,
r0, DLC, data and CRC: g + 8n bits with g = 34 (11-bit ID) or 54 (29-bit ID); worst case one stuff bit
per 4 bits after the first: floor((g + 8n - 1) / 4) (Davis et al., Real-Time Systems 35, 2007). Plus
13 fixed bits (CRC delimiter, ACK slot and delimiter, 7 EOF, 3 intermission).
    bits = g + 8n + 13 + floor((g + 8n - 1) / 4)        (135 bits for 8 bytes, 11-bit ID)

CAN FD data frame with bit-rate switch (ISO 11898-1:2015), n in {0..8, 12, 16, 20, 24, 32, 48, 64}:
- nominal (arbitration) bit rate: SOF, 11-bit ID, RRS, IDE, FDF, res, BRS = 17 bits (36 with a 29-bit
  ID) with their worst-case dynamic stuff bits floor((17 - 1) / 4) = 4, and the 13-bit tail (CRC
  delimiter counted here, conservatively, then ACK, ACK delimiter, EOF, intermission);
- data bit rate: ESI, DLC (5 bits), the data, the remaining dynamic stuff bits of the whole stuffed
  region (total floor((17 + 5 + 8n - 1) / 4) minus the 4 above), the 4-bit stuff count, the CRC
  (17 bits up to 16 bytes, 21 above) and its fixed stuff bits ceil((4 + crc) / 4) (6 or 7).
The caller chooses both bit rates (`BusConfig`); a CAN FD bus also carries classical frames, entirely at
the nominal rate.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

#: payload lengths a CAN FD frame can have (DLC 0..15)
FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)


def fd_padded_length(n_bytes: int) -> int:
    """The CAN FD payload length that carries n bytes (the next DLC length)."""
    for length in FD_LENGTHS:
        if length >= n_bytes:
            return length
    raise ValueError(f"a CAN FD frame carries at most 64 bytes, not {n_bytes}")


def classical_frame_bits(n_bytes: int, extended: bool = False) -> int:
    """Worst-case bits of a classical CAN data frame with n_bytes (0..8) of payload."""
    if not 0 <= n_bytes <= 8:
        raise ValueError(f"a classical CAN frame carries 0..8 bytes, not {n_bytes}")
    g = 54 if extended else 34
    stuffed = g + 8 * n_bytes
    return stuffed + 13 + (stuffed - 1) // 4


def fd_frame_bits(n_bytes: int, extended: bool = False) -> tuple[int, int]:
    """Worst-case bits of a CAN FD frame with bit-rate switch: (bits at nominal rate, bits at data rate)."""
    n = fd_padded_length(n_bytes)
    arbitration = 36 if extended else 17
    stuff_total = (arbitration + 5 + 8 * n - 1) // 4
    stuff_arbitration = (arbitration - 1) // 4
    crc = 17 if n <= 16 else 21
    fixed_stuff = -(-(4 + crc) // 4)
    nominal = arbitration + stuff_arbitration + 13
    data = 5 + 8 * n + (stuff_total - stuff_arbitration) + 4 + crc + fixed_stuff
    return nominal, data


@dataclass(frozen=True)
class BusConfig:
    """One physical bus: nominal bit rate and, for CAN FD, the data-phase bit rate (None: classical CAN)."""

    nominal_bitrate: int = 1_000_000
    data_bitrate: int | None = 5_000_000

    def __post_init__(self) -> None:
        if self.nominal_bitrate <= 0 or (self.data_bitrate is not None and self.data_bitrate <= 0):
            raise ValueError("bit rates must be positive")

    @property
    def is_fd(self) -> bool:
        return self.data_bitrate is not None

    @property
    def label(self) -> str:
        if self.data_bitrate is not None:
            return f"CAN FD {_rate(self.nominal_bitrate)}/{_rate(self.data_bitrate)}"
        return f"CAN {_rate(self.nominal_bitrate)}"


def _rate(bits_per_s: int) -> str:
    if bits_per_s % 1_000_000 == 0:
        return f"{bits_per_s // 1_000_000}M"
    if bits_per_s % 1000 == 0:
        return f"{bits_per_s // 1000}k"
    return str(bits_per_s)


def frame_time_s(n_bytes: int, is_fd: bool, bus: BusConfig, extended: bool = False) -> float:
    """Worst-case time one frame occupies the bus, s. A CAN FD frame on a classical bus is a ValueError."""
    if not is_fd:
        return classical_frame_bits(n_bytes, extended) / bus.nominal_bitrate
    if bus.data_bitrate is None:
        raise ValueError("a CAN FD frame cannot be sent on a classical CAN bus")
    nominal, data = fd_frame_bits(n_bytes, extended)
    return nominal / bus.nominal_bitrate + data / bus.data_bitrate


@dataclass(frozen=True)
class ScheduledMessage:
    """One message of the schedule: what the bus-load computation needs."""

    name: str
    frame_id: int
    sender: str
    segment: str
    cycle_s: float | None  # None: event message (not in the nominal load)
    length: int
    is_fd: bool

    def bits(self) -> int:
        """Worst-case bits on the wire (both phases added for CAN FD)."""
        return classical_frame_bits(self.length) if not self.is_fd else sum(fd_frame_bits(self.length))

    def load(self, bus: BusConfig) -> float:
        """Share of the bus this message takes (0..1); 0 for event messages."""
        if self.cycle_s is None:
            return 0.0
        return frame_time_s(self.length, self.is_fd, bus) / self.cycle_s


def bus_load(messages: Iterable[ScheduledMessage], bus: BusConfig) -> float:
    """Nominal load (0..1) of the periodic messages on one bus; ValueError if a CAN FD frame meets a classical bus."""
    return sum(m.load(bus) for m in messages)


def carries(messages: Iterable[ScheduledMessage], bus: BusConfig) -> bool:
    """False when the bus is classical and a message is CAN FD."""
    return bus.is_fd or not any(m.is_fd for m in messages)
