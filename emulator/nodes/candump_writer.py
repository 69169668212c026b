"""The run directory's can.log writer: python-can's writer machinery, candump -L lines of our own.

A module of its own because it imports python-can at the top, and `emulator.nodes.canlog` must not (it
keeps asammdf out of a process before `import can`)."""

from __future__ import annotations

import can

from emulator.protocol.candump import format_line, format_message


class CandumpWriter(can.io.generic.TextIOMessageWriter):
    """python-can writer of exact candump -L lines (no direction flag): the run directory's can.log.
    `channel` names the bus for a frame that carries none. A frame with no candump line (a classical frame
    of 9+ bytes) raises CandumpFormatError before anything is written.

    A data frame's line is its timestamp, then a head per (channel, ID, flags) made once by `format_line`
    and kept, then its data: the recorder writes every frame of the bench (80,000 a second at a 20 kHz
    current loop), and this is a quarter of `format_message`'s cost per frame; the same text."""

    def __init__(self, file, channel: str = "vcan0", **kwargs) -> None:
        super().__init__(file, mode="w", encoding="ascii")
        self.channel = channel
        self._heads: dict[tuple, str] = {}

    def on_message_received(self, msg) -> None:
        if msg.is_error_frame or msg.is_remote_frame or (not msg.is_fd and len(msg.data) > 8):
            self.file.write(format_message(msg, self.channel) + "\n")  # rare; raises where no line exists
            return
        key = (
            msg.channel,
            msg.arbitration_id,
            msg.is_extended_id,
            msg.is_fd,
            msg.bitrate_switch,
            msg.error_state_indicator,
        )
        head = self._heads.get(key)
        if head is None:
            name = self.channel if msg.channel is None else str(msg.channel)
            line = format_line(
                0.0,
                name,
                msg.arbitration_id,
                b"",
                is_fd=msg.is_fd,
                bitrate_switch=msg.bitrate_switch,
                error_state_indicator=msg.error_state_indicator,
                is_extended=msg.is_extended_id,
            )
            head = self._heads[key] = line[line.index(") ") + 1 :]  # " vcan0 123##1"
        self.file.write(f"({msg.timestamp:.6f}){head}{msg.data.hex().upper()}\n")
