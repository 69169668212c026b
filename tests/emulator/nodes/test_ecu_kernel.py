"""The ECU's io exchange (io sample and duty frame in one compiled call): the duties and fault code of
`ecu_io_sample` on the same arrays, and the duty frame the record codec and the E2E library give for them."""

import math

import numpy as np
from e2e.p01 import e2e_p01_protect

from controllers.diagnosis import DetectorConfig, OpenSwitchDetector
from controllers.foc import FocConfig, FocCurrentControl
from emulator.nodes.ecu import DUTY_FIELDS
from emulator.nodes.ecu_kernel import io_exchange_functions, pack_duty
from emulator.protocol import Protocol
from emulator.protocol.database import default_dbc_dir
from emulator.protocol.frame_kernel import FL_HEADER, SIG_ENTRY, SIG_MAX, FrameBuffers
from tests.controllers.test_diagnosis import NOMINAL, VDC

PROTO = Protocol.load(default_dbc_dir())


def test_the_io_exchange_is_the_io_sample_then_its_duty_frame():
    ts = 5e-5
    cfg = FocConfig("stsmc", NOMINAL, ts, vdc_v=VDC)
    foc, foc_alone = FocCurrentControl(cfg), FocCurrentControl(cfg)
    detector = OpenSwitchDetector(NOMINAL, ts, DetectorConfig())
    detector_alone = OpenSwitchDetector(NOMINAL, ts, DetectorConfig())
    duty = FrameBuffers(PROTO, "ECU2_Duty", DUTY_FIELDS)
    sense = FrameBuffers(PROTO, "PLANT_M2_Sense", PROTO.record_codec("PLANT_M2_Sense").fields)
    exchange, _ = io_exchange_functions(foc, detector, duty, sense)
    sample = foc_alone.io_sample_function(detector_alone)
    record, data_id = PROTO.record_codec("ECU2_Duty"), PROTO.data_id("ECU2_Duty")
    rng = np.random.default_rng(5)
    for n in range(400):
        ia, ib = (float(x) for x in rng.normal(0.0, 8.0, 2))
        gates_on, fresh = n % 150 < 120, n % 29 != 0
        args = (ia, ib, -ia - ib, 0.03 * n, 150.0, 12.0, VDC, gates_on, fresh)
        tick, counter = (n * 7) & 0xFFFF, n % 15
        code, packed = exchange(*args, float(tick), counter)
        da, db, dc, expected_code = sample(*args)
        assert packed and code == expected_code
        expected = bytearray(record.encode_saturating(1 if gates_on else 0, tick, da, db, dc))
        expected[1] |= counter
        e2e_p01_protect(expected, data_id, increment_counter=False)
        assert bytes(duty.out) == bytes(expected)
    assert [float(x) for x in detector.state] == [float(x) for x in detector_alone.state]
    assert exchange(math.nan, 0.0, 0.0, 0.0, 0.0, 1.0, VDC, True, True, 0.0, 0)[0] == -1  # not finite


def test_a_duty_frame_before_the_first_sample_is_packed_by_the_kernel():
    duty = FrameBuffers(PROTO, "ECU1_Duty", DUTY_FIELDS)
    assert pack_duty(duty, False, 3, 0.5, 0.5, 0.5, 4)
    expected = bytearray(PROTO.record_codec("ECU1_Duty").encode_saturating(0, 3, 0.5, 0.5, 0.5))
    expected[1] |= 4
    e2e_p01_protect(expected, PROTO.data_id("ECU1_Duty"), increment_counter=False)
    assert bytes(duty.out) == bytes(expected)
    assert duty.values() == (0.0, 3.0, 0.5, 0.5, 0.5)


def test_the_frame_exchange_is_the_sense_decode_then_the_io_exchange():
    """`ecu_io_frame_exchange`: the record's values (ints stay ints), then the io exchange on them (a
    fresh sample); a frame with a value out of range runs nothing (the arrays unchanged)."""
    ts = 5e-5
    cfg = FocConfig("pi", NOMINAL, ts, vdc_v=VDC)
    foc, foc_alone = FocCurrentControl(cfg), FocCurrentControl(cfg)
    detector = OpenSwitchDetector(NOMINAL, ts, DetectorConfig())
    detector_alone = OpenSwitchDetector(NOMINAL, ts, DetectorConfig())
    name = "PLANT_M1_Sense"
    record = PROTO.record_codec(name)
    duty, duty_alone = (FrameBuffers(PROTO, "ECU1_Duty", DUTY_FIELDS) for _ in range(2))
    sense = FrameBuffers(PROTO, name, record.fields)
    _, frame_exchange = io_exchange_functions(foc, detector, duty, sense)
    exchange, _ = io_exchange_functions(foc_alone, detector_alone, duty_alone, sense)
    rng = np.random.default_rng(9)
    for n in range(300):
        ia, ib = (float(x) for x in rng.normal(0.0, 6.0, 2))
        payload = record.encode_saturating(n, ia, ib, -ia - ib, (0.04 * n) % 6.28, 80.0, 0.01 * n, 48, 0)
        s = record.decode(payload)
        result = frame_exchange(payload, 4.0, 9.0, n % 100 < 80, float(n), n % 15)
        assert result[0] and tuple(result[3:]) == tuple(s)
        assert [type(v) for v in result[3:]] == [type(v) for v in s]
        expected = exchange(
            s.Ia, s.Ib, s.Ic, s.ThetaE, s.OmegaM * 4, 9.0, float(s.Vdc), n % 100 < 80, True, float(n), n % 15
        )
        assert result[1:3] == expected and bytes(duty.out) == bytes(duty_alone.out)
    # every PLANT_Mx_Sense payload decodes in range (its DBC ranges are its fields'): a narrower range
    # for ThetaE stands for a message where a corrupted frame does not
    sense.layout[FL_HEADER + SIG_ENTRY * record.fields.index("ThetaE") + SIG_MAX] = 1.0
    state = [float(x) for x in foc.state]
    bad = record.encode_saturating(0, 1.0, 1.0, -2.0, 3.0, 1.0, 0.0, 48, 0)
    assert not frame_exchange(bad, 4.0, 9.0, True, 0.0, 0)[0]
    assert [float(x) for x in foc.state] == state
