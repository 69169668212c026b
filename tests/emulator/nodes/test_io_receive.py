"""The io inputs' own receive path (`NodeLogic._io_receive_function`), which `receive` calls for every io
frame on every bus and the offline runner calls directly: tags unwrapped against the io period, a bad CRC
filed as the sender's next frame, a wrong length counted, an implausible sense tag counted and resynced."""

from __future__ import annotations

from emulator.nodes.factory import build_logic
from emulator.protocol import Protocol
from emulator.scenario import load
from tests.bench.conftest import REPO

N_IO = 20  # io periods per CAN tick at 20 kHz


def _logics():
    scenario = load(REPO / "scenarios" / "demo.toml", ["ecu.current_loop_hz=20000", "duration_s=0.01"])
    proto = Protocol.load()
    return proto, build_logic("ecu1", scenario, proto), build_logic("plant", scenario, proto)


def _sense(proto, plant, tag: int) -> tuple[int, bytes]:
    frame = plant.encode_record("PLANT_M1_Sense", (tag & 0xFFFF, 1.0, -0.5, -0.5, 0.1, 2.0, 0.3, 12.0, 0))
    return frame.frame_id, frame.data


def test_io_ids_take_their_own_path_and_others_the_general_one():
    proto, ecu, plant = _logics()
    sense_id = proto.frame_id("PLANT_M1_Sense")
    assert ecu.receive_function(sense_id) is not ecu.receive
    assert ecu.receive_function(proto.frame_id("SUP_MotorCmd")) == ecu.receive
    assert plant.receive_function(proto.frame_id("ECU1_Duty")) is not plant.receive


def test_sense_tags_unwrap_against_the_io_period_and_an_implausible_one_resyncs_on_the_second():
    proto, ecu, plant = _logics()
    queue = ecu.pending["PLANT_M1_Sense"]
    for tag in (70_000, 70_001):  # beyond the 16-bit Tick: unwrapped against now_tick * N_IO
        ecu.receive(*_sense(proto, plant, tag), 70_000 // N_IO)
    assert [p.tick for p in queue] == [70_000, 70_001] and ecu.last_io_seen == 70_001
    far = 70_001 + 10 * N_IO  # beyond the window of IO_TAG_WINDOW_TICKS CAN ticks
    ecu.receive(*_sense(proto, plant, far), 70_000 // N_IO)
    assert ecu.rx.bad_tag == 1 and len(queue) == 2
    ecu.receive(*_sense(proto, plant, far + 1), 70_000 // N_IO)  # the next one in that sequence: resync
    assert ecu.rx.bad_tag == 1 and queue[-1].tick == far + 1
    frame_id, data = _sense(proto, plant, far + 2)
    ecu.receive(frame_id, data[:-1], 70_000 // N_IO)
    assert ecu.rx.bad_length == 1 and ecu.rx.frames == 5 and len(queue) == 3


def test_a_duty_frame_with_a_bad_crc_is_due_as_the_senders_next_frame():
    proto, ecu, plant = _logics()
    good = ecu.encode_record("ECU1_Duty", (1, 41, 0.5, 0.5, 0.5))
    plant.receive(good.frame_id, good.data, 2)
    bad = bytearray(ecu.encode_record("ECU1_Duty", (1, 500, 0.5, 0.5, 0.5)).data)
    bad[0] ^= 0xFF  # the CRC byte: the tag 500 is not trustworthy
    plant.receive(good.frame_id, bytes(bad), 2)
    queue = plant.pending["ECU1_Duty"]
    assert [(p.tick, p.crc_ok, p.stand_in) for p in queue] == [(41, True, False), (42, False, False)]
