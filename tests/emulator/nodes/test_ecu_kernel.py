"""The ECU's io exchange (io sample and duty frame in one compiled call): the duties and fault code of
`ecu_io_sample` on the same arrays, and the duty frame the record codec and the E2E library give for them."""

import math

import numpy as np
from e2e.p01 import e2e_p01_protect

from controllers.diagnosis import DetectorConfig, OpenSwitchDetector
from controllers.foc import FocConfig, FocCurrentControl
from emulator.nodes.ecu import DUTY_FIELDS
from emulator.nodes.ecu_kernel import DutyFrameKernel
from emulator.protocol import Protocol
from emulator.protocol.database import default_dbc_dir
from tests.controllers.test_diagnosis import NOMINAL, VDC

PROTO = Protocol.load(default_dbc_dir())


def test_the_io_exchange_is_the_io_sample_then_its_duty_frame():
    ts = 5e-5
    cfg = FocConfig("stsmc", NOMINAL, ts, vdc_v=VDC)
    foc, foc_alone = FocCurrentControl(cfg), FocCurrentControl(cfg)
    detector = OpenSwitchDetector(NOMINAL, ts, DetectorConfig())
    detector_alone = OpenSwitchDetector(NOMINAL, ts, DetectorConfig())
    duty = DutyFrameKernel(PROTO, "ECU2_Duty", DUTY_FIELDS)
    exchange = duty.io_exchange_function(foc, detector)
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
    duty = DutyFrameKernel(PROTO, "ECU1_Duty", DUTY_FIELDS)
    assert duty.pack(False, 3, 0.5, 0.5, 0.5, 4)
    expected = bytearray(PROTO.record_codec("ECU1_Duty").encode_saturating(0, 3, 0.5, 0.5, 0.5))
    expected[1] |= 4
    e2e_p01_protect(expected, PROTO.data_id("ECU1_Duty"), increment_counter=False)
    assert bytes(duty.out) == bytes(expected)
    assert duty.values() == (0.0, 3.0, 0.5, 0.5, 0.5)
