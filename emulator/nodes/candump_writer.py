"""The run directory's can.log writer: python-can's writer machinery, candump -L lines of our own.

A module of its own because it imports python-can at the top, and `emulator.nodes.canlog` must not (it
keeps asammdf out of a process before `import can`)."""

from __future__ import annotations

import can

from emulator.protocol.candump import format_message


class CandumpWriter(can.io.generic.TextIOMessageWriter):
    """python-can writer of exact candump -L lines (no direction flag): the run directory's can.log.
    `channel` names the bus for a frame that carries none. A frame with no candump line (a classical frame
    of 9+ bytes) raises CandumpFormatError before anything is written."""

    def __init__(self, file, channel: str = "vcan0", **kwargs) -> None:
        super().__init__(file, mode="w", encoding="ascii")
        self.channel = channel

    def on_message_received(self, msg) -> None:
        self.file.write(format_message(msg, self.channel) + "\n")
