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


def test_io_consumer_is_consume_of_the_io_input():
    """`NodeLogic.io_consumer` (its one-frame fast case and its fall-back to `consume`) gives what `consume`
    gives, with the same queue, input state and receiver counts: frames in time, lost, late, several
    pending, a frame of the wrong length, the input absent after timeouts, and realtime."""
    import random

    proto, ecu, plant = _logics()
    _, twin, _ = _logics()
    name = "PLANT_M1_Sense"
    consume_io = twin.io_consumer(name, twin.sense_rx, twin.io_s)
    rng = random.Random(7)
    backlog: list[tuple[int, bytes]] = []
    for j in range(1, 400):
        roll = rng.random()
        frame = _sense(proto, plant, j)
        if roll < 0.1:
            backlog.append(frame)  # late: delivered with a later one
        elif roll < 0.15:
            pass  # lost
        else:
            for frame_id, data in [*backlog, frame]:
                if rng.random() < 0.03:
                    data = data[:-1]
                for logic in (ecu, twin):
                    logic.receive_function(frame_id)(frame_id, data, j // N_IO)
            backlog.clear()
        if j % 97 == 0:
            for logic in (ecu, twin):
                logic.note_timeout([name])
                logic.note_timeout([name])  # absent
        realtime = j % 131 == 0
        expected = ecu.consume(name, ecu.sense_rx, j, realtime, ecu.io_s)
        assert consume_io(j, realtime) == expected, j
        assert list(twin.pending[name]) == list(ecu.pending[name])
        assert twin.input_state[name] == ecu.input_state[name]
        assert twin.sense_rx.counts.as_dict() == ecu.sense_rx.counts.as_dict()
        assert twin.rx == ecu.rx


def test_record_encoder_shares_the_senders_alive_counter():
    proto, ecu, _ = _logics()
    encode = ecu.record_encoder("ECU1_Duty")
    assert ecu.record_encoder("ECU1_Duty") is encode
    frames = [
        (encode if i % 2 else lambda v: ecu.encode_record("ECU1_Duty", v))((1, i, 0.5, 0.25, 0.75))
        for i in range(20)
    ]
    assert [f.data[1] & 0x0F for f in frames] == [i % 15 for i in range(20)]
    assert {(f.name, f.frame_id, f.is_fd) for f in frames} == {
        ("ECU1_Duty", proto.frame_id("ECU1_Duty"), True)
    }
