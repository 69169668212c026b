"""The bench's own vocabulary on the bus: node names, the bench states of `PLANT_Tick`, the hello
messages, the two motors, and the one decode of `PLANT_Tick` that every layer above uses.

`PLANT_Tick` (sent by the plant, the bench clock) carries the full 32-bit tick and `BenchState`:
waiting (handshake: every expected node answers with its hello), running (tick k), stopping (the end of
the run, sent once with the tick count).
"""

from __future__ import annotations

from dataclasses import dataclass

from emulator.protocol.database import Protocol

#: every node of the bench
NODE_NAMES = ("plant", "ecu1", "ecu2", "supervisor", "injector", "recorder")
#: the nodes that answer the plant's handshake, and the message each answers with
HELLO_OF = {"ecu1": "ECU1_Hello", "ecu2": "ECU2_Hello", "supervisor": "SUP_Hello", "injector": "FI_Hello"}
#: every node's heartbeat (GenMsgCycleTime 100 ms): the handshake answerers' hellos and the plant's
HEARTBEAT_OF = {"plant": "PLANT_Hello", **HELLO_OF}
#: each bus speaker's node name in the DBC (the senders of its messages)
DBC_NODE_OF = {"plant": "PLANT", "ecu1": "ECU1", "ecu2": "ECU2", "supervisor": "SUP", "injector": "FI"}
#: nodes the injector may kill or freeze
FAULTABLE_NODES = ("ecu1", "ecu2", "supervisor")

#: PLANT_Tick.BenchState (DBC value table)
BENCH_WAITING, BENCH_RUNNING, BENCH_STOPPING = 0, 1, 2
#: *_Hello.NodeState: ready (the handshake answer), running (the heartbeat during the run)
NODE_READY, NODE_RUNNING = 1, 2
#: *_Hello.ProtocolVersion of this bench
PROTOCOL_VERSION = 1

#: the two motors (and their ECUs), numbered as in the DBC (ECU1_*, PLANT_M1_*)
MOTORS = (1, 2)
#: the messages sent once per io period on the two-rate bench, tagged with the io period index (docs/design.md,
#: "Two rates"); every other message, PLANT_Vehicle on the io segment included, goes once per CAN tick
IO_RATE_MESSAGES = frozenset({"PLANT_M1_Sense", "PLANT_M2_Sense", "ECU1_Duty", "ECU2_Duty"})


def other_motor(motor: int) -> int:
    """The other motor of the pair (1 <-> 2): the peer ECU, the healthy motor beside a faulty one."""
    if motor not in MOTORS:
        raise ValueError(f"motor must be 1 or 2, got {motor!r}")
    return 3 - motor


@dataclass(frozen=True)
class BenchTick:
    """One decoded `PLANT_Tick`: the bench tick and the bench state."""

    tick: int
    state: int


class BenchTickDecoder:
    """Recognises and decodes `PLANT_Tick` frames (raises ProtocolError on a bad payload)."""

    def __init__(self, proto: Protocol) -> None:
        self.frame_id = proto.frame_id("PLANT_Tick")
        self._codec = proto.codec("PLANT_Tick")

    def matches(self, frame_id: int, is_extended_id: bool = False) -> bool:
        return frame_id == self.frame_id and not is_extended_id

    def decode(self, data: bytes | bytearray) -> BenchTick:
        signals = self._codec.decode(bytes(data))
        return BenchTick(int(signals["Tick"]), int(signals["BenchState"]))


def bench_tick_signals(tick: int, state: int) -> dict[str, int]:
    """The signal values of `PLANT_Tick` for (tick, state), to encode."""
    return {"Tick": tick, "BenchState": state}
