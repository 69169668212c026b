"""The plant's sense frame (sample and frame in one compiled call): the sample `Plant.sense` gives (the same
noise, in order), kept as the plant's last sample, and the frame the record codec gives for it."""

import math

from emulator.nodes.plant import SENSE_FIELDS
from emulator.nodes.plant_kernel import sense_frame
from emulator.physics.parameters import PlantParams, SensorParams
from emulator.physics.plant import Plant
from emulator.protocol import Protocol
from emulator.protocol.database import default_dbc_dir
from emulator.protocol.frame_kernel import FrameBuffers

PROTO = Protocol.load(default_dbc_dir())


def test_the_sense_frame_is_the_sample_then_its_record_encode():
    noisy = PlantParams(
        sensors=SensorParams(
            current_noise_a=0.1, speed_noise_rad_s=0.01, current_lsb_a=0.01, current_shunts=2
        )
    )
    plant, alone = Plant(noisy, 7), Plant(noisy, 7)
    frame = FrameBuffers(PROTO, "PLANT_M2_Sense", SENSE_FIELDS)
    record = PROTO.record_codec("PLANT_M2_Sense")
    for p in (plant, alone):
        p.set_state(motor_angle_rad=1.3, iq_a=(5.0, -3.0))
    for n in range(300):
        tick = float(n * 11 % 65536)
        assert plant.sense_with(2, sense_frame, frame.layout, frame.out, tick, 48.0)
        s = alone.sense(2)
        sample = plant.trace_values()
        assert [sample[f"m2_{c}_meas"] for c in ("ia", "ib", "ic")] == [s.ia, s.ib, s.ic]
        expected = record.encode_saturating(
            int(tick), s.ia, s.ib, s.ic, s.theta_e, s.omega_m, s.theta_m, 48.0, 0
        )
        assert bytes(frame.out) == expected
        assert all(type(v) is float for v in plant._last_sample[1])  # the trace writes them with repr
    assert not math.isnan(frame.values()[1])
