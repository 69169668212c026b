"""Plant API contract: bad inputs, parameter tables, sensors, environment profiles, trace columns."""

import math

import numpy as np
import pytest

from emulator.physics import kernels
from emulator.physics.environment import DoubleLaneChange, LoadProfile, SteeringStep
from emulator.physics.parameters import (
    STEERING_WHEEL_TO_MOTOR_RATIO,
    PlantParams,
    SensorParams,
    VehicleParams,
    plant_params_from_tables,
)
from emulator.physics.plant import Plant

GOOD = (0.5, 0.5, 0.5)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(duties1=(math.nan, 0.5, 0.5)), r"duties1\[0\] is not finite"),
        (dict(duties2=(0.5, math.inf, 0.5)), r"duties2\[1\] is not finite"),
        (dict(duties1=(0.5, 0.5, 1.2)), r"duties1\[2\] = 1.2 is outside the duty range"),
        (dict(duties2=(-0.01, 0.5, 0.5)), r"duties2\[0\] = -0.01 is outside"),
        (dict(duties1=(0.5, 0.5)), r"three duty cycles"),
        (dict(dt_s=0.0), r"dt_s must be a finite positive"),
        (dict(dt_s=-1e-3), r"dt_s must be a finite positive"),
        (dict(dt_s=math.nan), r"dt_s must be a finite positive"),
        (dict(ext_torque1_nm=math.nan), r"ext_torque1_nm must be a finite"),
    ],
)
def test_bad_inputs_raise_and_integrate_nothing(kwargs, match):
    plant = Plant(PlantParams(), 0)
    plant.step((0.6, 0.5, 0.5), True, GOOD, True, 0.0, 0.0, 1e-3)
    before = plant.trace_values()
    args = dict(
        duties1=GOOD,
        gate_enable1=True,
        duties2=GOOD,
        gate_enable2=True,
        ext_torque1_nm=0.0,
        ext_torque2_nm=0.0,
        dt_s=1e-3,
    )
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        plant.step(**args)
    assert plant.trace_values() == before


def test_gate_fault_api():
    plant = Plant(PlantParams(), 0)
    with pytest.raises(ValueError, match="motor must be 1 or 2"):
        plant.set_gate_open(3, 1)
    with pytest.raises(ValueError, match="open_mask"):
        plant.set_gate_open(1, 64)
    plant.set_gate_open(1, 0b1)
    plant.set_gate_open(1, 0b100)
    assert plant.gate_open_mask(1) == 0b101 and plant.gate_open_mask(2) == 0
    tv = plant.trace_values()
    assert tv["m1_fault"] == 1.0 and tv["m2_fault"] == 0.0


def test_trace_has_the_contract_columns():
    tv = Plant(PlantParams(), 0).trace_values()
    per_motor = (
        "ia ib ic id iq theta_m vd vq va vb vc theta_e omega_m torque load_torque fault ext_torque".split()
    )
    for name in ["rack_x", "delta_f"] + [f"m{m}_{c}" for m in (1, 2) for c in per_motor]:
        assert name in tv and isinstance(tv[name], float)


def test_parameter_tables():
    params = plant_params_from_tables(
        {
            "motor1": {"R": 0.7185, "pole_pairs": 4},
            "inverter": {"vdc": 100},
            "plant": {"model": "switching", "substep_s": 25e-6},
        }
    )
    assert params.motor1.R == 0.7185 and params.motor2.R == 0.958
    assert params.inverter.vdc == 100.0 and params.model == "switching" and params.substep_s == 25e-6
    with pytest.raises(ValueError, match=r"unknown key 'Rs' in \[motor2\]; allowed: R, Ld, Lq"):
        plant_params_from_tables({"motor2": {"Rs": 1.0}})
    with pytest.raises(ValueError, match=r"unknown parameter table 'motor3'"):
        plant_params_from_tables({"motor3": {}})
    with pytest.raises(ValueError, match=r"inverter.vdc must be a number"):
        plant_params_from_tables({"inverter": {"vdc": "150"}})
    with pytest.raises(ValueError, match="model"):
        plant_params_from_tables({"plant": {"model": "exact"}})
    with pytest.raises(ValueError, match=r"motor1\.R must be a finite positive"):  # names the motor
        plant_params_from_tables({"motor1": {"R": -1.0}})


def test_operating_points_exist_within_vdc():
    """The consistency calculation of parameters.py: 40 A at 84 rad/s fits the SVPWM limit vdc/sqrt(3)."""
    p = PlantParams()
    m = p.motor1
    we = m.pole_pairs * 84.0
    v = math.hypot(m.R * 40.0 + we * m.psi_f, we * m.Lq * 40.0)
    assert v < p.inverter.vdc / math.sqrt(3.0)
    assert 20.0 / m.torque_constant_nm_per_a < 40.0 < 30.0 / m.torque_constant_nm_per_a + 1e-9
    # 45 deg steering wheel = 720 deg motor, and the wheels follow theta_m / 256
    assert STEERING_WHEEL_TO_MOTOR_RATIO * 45.0 == 720.0
    assert p.mechanics.motor_per_wheel_ratio == pytest.approx(256.0)


def test_sensors_are_ideal_by_default_and_seeded_otherwise():
    plant = Plant(PlantParams(), 0)
    plant.set_state(motor_angle_rad=1.3, motor_speed_rad_s=10.0, iq_a=(5.0, 5.0))
    s = plant.sense(1)
    assert (s.ia, s.ib, s.ic) == pytest.approx(plant.phase_currents(1), abs=1e-12)
    assert s.theta_m == pytest.approx(1.3) and s.theta_e == pytest.approx((4 * 1.3) % (2 * math.pi))
    noisy = PlantParams(
        sensors=SensorParams(
            current_shunts=2,
            current_noise_a=0.1,
            current_lsb_a=0.01,
            current_offset_a=(0.2, 0.0, 0.0),
            encoder_counts_per_rev=4096,
        )
    )
    samples = []
    for seed in (7, 7, 8):
        p = Plant(noisy, seed)
        p.set_state(motor_angle_rad=1.3, iq_a=(5.0, 5.0))
        samples.append([p.sense(1) for _ in range(200)])
    assert samples[0] == samples[1] and samples[0] != samples[2]
    ia = np.array([x.ia for x in samples[0]])
    true_ia = plant.phase_currents(1)[0]
    assert np.mean(ia) - true_ia == pytest.approx(0.2, abs=0.03)  # offset
    assert np.std(ia) == pytest.approx(0.1, rel=0.2)  # noise
    assert np.allclose(np.round(ia / 0.01), ia / 0.01)  # quantised
    assert all(x.ic == -x.ia - x.ib for x in samples[0])  # two shunts
    lsb = 2 * math.pi / 4096
    assert samples[0][0].theta_m <= 1.3 and 1.3 - samples[0][0].theta_m < lsb


def test_load_profile_steps_and_ramps():
    prof = LoadProfile.from_entries(
        [(0.1, "both", 10.0), {"t": 0.5, "motor": 1, "torque": 20.0, "ramp_s": 0.1}, (0.55, 2, 0.0)]
    )
    assert prof.torques(0.05) == (0.0, 0.0)
    assert prof.torques(0.2) == (10.0, 10.0)
    assert prof.torque(1, 0.55) == pytest.approx(15.0)
    assert prof.torques(0.7) == (20.0, 0.0)
    assert LoadProfile.paper().torques(0.6) == (20.0, 20.0)
    with pytest.raises(ValueError, match="motor must be 1, 2 or 'both'"):
        LoadProfile.from_entries([(0.1, 3, 1.0)])
    with pytest.raises(ValueError, match="unknown key 'torq'"):
        LoadProfile.from_entries([{"t": 0.1, "motor": 1, "torq": 1.0}])


def test_steering_step():
    step = SteeringStep(t0_s=0.1, angle_rad=math.radians(45))
    assert step.steer(0.05) == (0.0, 0.0)
    assert step.steer(0.2)[0] * STEERING_WHEEL_TO_MOTOR_RATIO == pytest.approx(math.radians(720))


def test_double_lane_change_driver_stays_in_the_iso_lanes():
    """Ideal steering (wheel angle = request / 16) on the plant's bicycle model at 60 km/h: the pure-pursuit
    driver keeps the vehicle's centre within (lane half width - half vehicle width) of every lane centre."""
    vp = VehicleParams()
    vehp = np.array(
        [
            vp.speed_mps,
            vp.mass_kg,
            vp.yaw_inertia_kgm2,
            vp.a_m,
            vp.b_m,
            vp.C_f,
            vp.C_r,
            vp.trail_m,
            vp.sliding_slip_angle_rad,
            vp.min_speed_mps,
        ]
    )
    driver = DoubleLaneChange(speed_mps=vp.speed_mps)
    track = driver.track
    halves = track.lane_half_widths_m(vp.width_m)
    veh = np.zeros(kernels.N_VEH)
    h = 1e-3
    worst = [0.0, 0.0, 0.0]
    peak_y = 0.0
    for k in range(int(track.length_m / vp.speed_mps / h)):
        sw, _ = driver.steer(k * h, veh[4], veh[3], veh[2])
        kernels.vehicle_euler(veh, sw / driver.steering_ratio, h, vehp)
        x, err = veh[4], abs(veh[3] - track.centre_y(veh[4]))
        peak_y = max(peak_y, veh[3])
        lane = 0 if x < 15 else 1 if 45 <= x <= 70 else 2 if x >= 95 else None
        if lane is not None:
            worst[lane] = max(worst[lane], err)
    for lane in range(3):
        assert worst[lane] < halves[lane] - 0.5 * vp.width_m
    assert peak_y > 3.2


def test_step_average_sums_equal_the_per_key_sums_bit_for_bit():
    """add_step_averages (one array add per step, the two-rate plant's tick averages) gives the same
    floats as adding last_step_averages value by value."""
    plant = Plant(PlantParams())
    columns = plant.step_average_columns()
    sums = plant.new_step_average_sums()
    by_key = {(m, key): 0.0 for m in (1, 2) for key in columns}
    for s in range(20):
        duties = (0.5 + 0.01 * s, 0.45, 0.5)
        plant.step(duties, True, GOOD, True, 0.3, -0.2, 5e-5)
        plant.add_step_averages(sums)
        for m in (1, 2):
            for key, value in plant.last_step_averages(m).items():
                by_key[(m, key)] += value
    assert {(m, key): sums[m - 1, col] for m in (1, 2) for key, col in columns.items()} == by_key
    assert any(v != 0.0 for v in by_key.values())


def test_load_profile_segments_equal_walking_the_entries():
    """`LoadProfile.torque` (bisection over precomputed segments) against the definition: walk the entries
    begun by t, each one starting a step or ramp from the value its predecessor had reached."""
    import math
    import random

    def walked(profile, motor, t):
        def segment(start, target, t0, ramp, at):
            return target if ramp <= 0.0 or at >= t0 + ramp else start + (target - start) * (at - t0) / ramp

        start, target, t0, ramp = 0.0, 0.0, -math.inf, 0.0
        for entry in profile.entries:
            if entry.t_s > t:
                break
            if motor in entry.motors:
                start = segment(start, target, t0, ramp, entry.t_s)
                target, t0, ramp = entry.torque_nm, entry.t_s, entry.ramp_s
        return segment(start, target, t0, ramp, t)

    rng = random.Random(5)
    for _ in range(100):
        entries = [
            {
                "t": rng.choice([0.0, 0.1, 0.1, rng.uniform(0.0, 1.0)]),
                "motor": rng.choice([1, 2, "both"]),
                "torque": rng.uniform(-20.0, 20.0),
                "ramp_s": rng.choice([0.0, 0.05, rng.uniform(0.0, 0.5)]),
            }
            for _ in range(rng.randint(0, 5))
        ]
        profile = LoadProfile.from_entries(entries)
        times = [rng.uniform(0.0, 1.5) for _ in range(50)] + [e["t"] for e in entries]
        for t in times:
            for motor in (1, 2):
                assert profile.torque(motor, t) == walked(profile, motor, t), (entries, t, motor)
