"""The asymmetry keys (per-motor sensors, gear backlash) and the fault-semantics options (whole open leg,
the paper's load semantics, the PI without anti-windup): validation with one clear line, and what each
does physically."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from controllers.current_loops.pi import PiCurrentLoop, PiGains
from controllers.current_loops.plant_model import MotorNominal
from controllers.load_transfer import log_shares
from emulator import cli
from emulator import scenario as scenario_mod
from emulator.errors import UsageError
from emulator.nodes.load_semantics import PaperLoadTransfer
from emulator.physics import kernels
from emulator.physics._jit import reference_kernels
from emulator.physics.parameters import MechanicsParams, PlantParams
from emulator.physics.plant import Plant

REPO = Path(__file__).resolve().parents[2]
E3 = str(REPO / "scenarios" / "paper" / "e3_fault_early.toml")


def _validate(**tables):
    return scenario_mod.validate({"name": "t", **tables})


def test_a_motor_can_override_the_shared_sensor_keys():
    sc = _validate(sensors={"current_noise_a": 0.1, "motor1": {"current_gain": [1.02, 1.02, 1.02]}})
    assert sc.plant.motor_sensors(1).current_gain == (1.02, 1.02, 1.02)
    assert sc.plant.motor_sensors(1).current_noise_a == 0.1  # the shared keys stay
    assert sc.plant.motor_sensors(2) == sc.plant.sensors
    assert sc.data["sensors"]["motor1"] == {"current_gain": (1.02, 1.02, 1.02)}
    assert "motor1" not in _validate(sensors={"current_noise_a": 0.1}).data["sensors"]


@pytest.mark.parametrize(
    ("sensors", "words"),
    [
        ({"motor2": {"foo": 1}}, "unknown key 'foo' in [sensors.motor2]"),
        ({"motor1": {"current_gain": 2}}, "sensors.motor1.current_gain must be three finite numbers"),
        ({"motor1": {"current_noise_a": -1.0}}, "sensors.motor1.current_noise_a"),
        ({"motor1": 3}, "[sensors.motor1] must be a table"),
    ],
)
def test_bad_per_motor_sensor_keys_are_one_clear_error(sensors, words):
    with pytest.raises(UsageError) as err:
        _validate(sensors=sensors)
    assert words in str(err.value) and "\n" not in str(err.value)


def test_the_plant_samples_each_motor_with_its_own_sensors():
    params = _validate(sensors={"motor1": {"current_gain": [1.1, 1.1, 1.1]}}).plant
    plant = Plant(params, seed=1)
    plant.set_state(motor_angle_rad=0.3, iq_a=[10.0, 10.0])
    true1, true2 = plant.phase_currents(1), plant.phase_currents(2)
    s1, s2 = plant.sense(1), plant.sense(2)
    assert s1.ib == pytest.approx(1.1 * true1[1]) and s2.ib == pytest.approx(true2[1])


def test_a_whole_open_leg_is_both_switches_of_the_phase():
    fault = {"t": 0.1, "kind": "gate_open", "motor": 1}
    assert _validate(faults=[{**fault, "switch": "leg_b"}]).faults[0].switches == ("S3", "S4")
    assert _validate(faults=[{**fault, "switches": ["S3", "leg_b"]}]).faults[0].switches == ("S3", "S4")
    with pytest.raises(UsageError, match="leg_d"):
        _validate(faults=[{**fault, "switch": "leg_d"}])


def test_load_semantics_and_pi_keys_are_validated(capsys):
    with pytest.raises(UsageError, match="load_semantics = 'ours' is not allowed"):
        _validate(load_semantics="ours")
    with pytest.raises(UsageError, match=r"ecu.pi_bandwidth_hz = 500 must be 0 .* \(0, 110.3"):
        _validate(ecu={"pi_bandwidth_hz": 500.0, "current_loop_hz": 1000.0})
    with pytest.raises(UsageError, match=r"ecu.pi_bandwidth_hz = 3000 must be 0 .* \(0, 2206.3"):
        _validate(ecu={"pi_bandwidth_hz": 3000.0})  # at the default 20 kHz loop
    with pytest.raises(UsageError, match="ecu.pi_anti_windup must be true or false"):
        _validate(ecu={"pi_anti_windup": "no"})
    assert cli.main(["offline", E3, "--set", "load_semantics=1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "load_semantics" in err


def test_the_paper_load_semantics_move_the_loads_along_eq_10():
    transfer = PaperLoadTransfer(lambda t: (10.0, 10.0), duration_s=0.05, n_steps=11)
    assert transfer(0.2) == (10.0, 10.0)  # no fault yet: the profile
    transfer.note_gate_fault(2, 0.15)
    transfer.note_gate_fault(1, 0.16)  # only the first fault moves the loads
    healthy, faulty = transfer(0.15 + 0.05 * 3.5 / 11)
    assert (faulty, healthy) == pytest.approx(log_shares(3, 11, 20.0))
    assert transfer(0.3) == pytest.approx((20.0, 0.0))


def test_the_paper_load_semantics_on_the_bench(tmp_path):
    """e3 cut short: after the transfer the faulty motor's shaft carries no external load, the healthy one
    both (20 N m); with ours both keep 10 N m."""
    ends = {}
    for semantics in ("paper", "shaft"):
        out = tmp_path / semantics
        args = ["offline", E3, "--out", str(out), "--set", "duration_s=0.26", "--set", "controller=pi"]
        assert cli.main([*args, "--set", f'load_semantics="{semantics}"']) == 0
        with (out / "trace.csv").open() as fh:
            last = list(csv.DictReader(fh))[-1]
        ends[semantics] = (float(last["m1_ext_torque"]), float(last["m2_ext_torque"]))
    assert ends["paper"] == pytest.approx((0.0, 20.0))
    assert ends["shaft"] == pytest.approx((10.0, 10.0))


def test_a_pi_without_anti_windup_runs_past_the_voltage_limit():
    nominal = MotorNominal(r_ohm=0.958, ld_h=3.95e-4, lq_h=3.95e-4, psi_f_wb=0.125, pole_pairs=4)
    gains = PiGains.design(nominal.axis("q"), 1e-3)
    with_aw, without = PiCurrentLoop(gains, 1e-3), PiCurrentLoop(gains, 1e-3, anti_windup=False)
    for _ in range(50):  # a demand the limit cannot meet: both saturate
        assert with_aw.step(100.0, 0.0, 0.0, 5.0) == without.step(100.0, 0.0, 0.0, 5.0) == 5.0
    # the demand is met: the loop with anti-windup leaves the limit at once, the other stays wound up
    assert with_aw.step(100.0, 100.0, 0.0, 5.0) < 5.0
    assert without.step(100.0, 100.0, 0.0, 5.0) == 5.0
    assert PiGains.design(nominal.axis("q"), 1e-3, 2 * math.pi * 10.0).kp_v_per_a < gains.kp_v_per_a


def test_a_negative_backlash_is_one_clear_error():
    with pytest.raises(UsageError, match="mechanics.backlash_m2_rad must be a finite non-negative number"):
        _validate(mechanics={"backlash_m2_rad": -0.01})


def test_backlash_is_a_dead_band_in_the_gear_torque():
    mp = MechanicsParams(backlash_m1_rad=0.02)
    plant = Plant(PlantParams(mechanics=mp))
    mechp = plant._mechp
    ratio = mp.G / mp.r_p
    for twist, expected in ((0.005, 0.0), (-0.009, 0.0), (0.03, mp.K_m1 * 0.02), (-0.03, -mp.K_m1 * 0.02)):
        mech = np.array([twist, 0.0, 0.0, 0.0, 0.0, 0.0])
        assert kernels.gear_torque(0, mech, mechp) == pytest.approx(expected, abs=1e-12)
        assert kernels.gear_torque(1, mech, mechp) == 0.0  # motor 2's gear: no twist, no torque
    mech = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 1.0 / ratio])
    assert kernels.gear_torque(0, mech, mechp) == 0.0  # inside the band no damper either


def test_backlash_compiled_equals_reference_and_lets_the_motor_turn_freely():
    params = PlantParams(mechanics=MechanicsParams(backlash_m1_rad=0.05))
    traces = []
    for k in (None, reference_kernels()):
        plant = Plant(params, kernels=k)
        for _ in range(5):  # motor 1 pushed with a small torque for 5 ms, the rack held by friction
            plant.step((0.5, 0.5, 0.5), False, (0.5, 0.5, 0.5), False, -0.5, 0.0, 1e-3)
        traces.append((plant.motor_angle(1), plant.gear_torque(1), plant.rack()[0]))
    assert traces[0] == pytest.approx(traces[1], rel=1e-9, abs=1e-15)
    angle, gear, _ = traces[0]
    assert 0 < angle < 0.025 and gear == 0.0  # still inside the half band: the gear carries nothing
