"""Build a node's logic from a resolved scenario: the one place where scenario keys meet the laws.

The ECUs and the supervisor are designed from the *nominal* motor (the physics defaults: what the ECU
supplier's datasheet says), not from the scenario's `[motor1]`/`[motor2]`, which are the plant's truth and
may carry a mismatch the controllers do not know about. Mechanics, inverter and vehicle data are the
scenario's (the supervisor is calibrated for the actuator it is fitted to).
"""

from __future__ import annotations

import math
from pathlib import Path

from emulator.errors import UsageError
from emulator.metrics import RMS_WINDOW_S, rms_window_ticks
from emulator.protocol import Protocol
from emulator.scenario import Scenario


def _nominal_motor():
    from controllers.current_loops.plant_model import MotorNominal
    from emulator.physics.parameters import MotorParams

    m = MotorParams()
    return MotorNominal(r_ohm=m.R, ld_h=m.Ld, lq_h=m.Lq, psi_f_wb=m.psi_f, pole_pairs=m.pole_pairs), m


def build_ecu(index: int, scenario: Scenario, proto: Protocol):
    from controllers.coupling import CouplingConfig, MeanDeviationCoupling
    from controllers.diagnosis import DetectorConfig, OpenSwitchDetector
    from controllers.foc import FocConfig, FocCurrentControl
    from emulator.nodes.ecu import EcuLogic

    nominal, _ = _nominal_motor()
    foc = FocCurrentControl(
        FocConfig(
            kind=scenario.controller,
            motor=nominal,
            tick_s=scenario.io_s,  # the current law runs on every io sample
            vdc_v=scenario.plant.inverter.vdc,
            stsmc_discretisation=scenario.ecu.stsmc_discretisation,
            pi_anti_windup=scenario.ecu.pi_anti_windup,
            pi_bandwidth_rad_s=2.0 * math.pi * scenario.ecu.pi_bandwidth_hz or None,
            stsmc_gamma=scenario.ecu.stsmc_gamma or None,  # 0: the kind's own gains
            stsmc_beta=scenario.ecu.stsmc_beta or None,
        )
    )
    coupling_config = CouplingConfig(kind=scenario.coupling, tick_s=scenario.tick_s)
    table = None
    if coupling_config.kind == "fuzzy-pid":
        from emulator.nodes.gain_table_cache import cached_gain_table

        table = cached_gain_table(coupling_config.table_points)
    coupling = MeanDeviationCoupling(coupling_config, table)
    inverter = scenario.plant.inverter
    # the ECU programs its inverter's dead time: the phase-voltage error it makes is known, not measured
    dead_time_error_v = 4.0 / 3.0 * inverter.vdc * inverter.dead_time_s * inverter.pwm_hz
    diagnosis = DetectorConfig(
        inverter_voltage_error_v=dead_time_error_v, test_current_a=float(scenario.ecu.leg_test_current_a)
    )
    # one current sample per io period (per tick on the single-rate bench)
    detector = OpenSwitchDetector(nominal, scenario.io_s, diagnosis) if scenario.ecu.detector else None
    return EcuLogic(proto, scenario, index, foc, coupling, detector)


def build_supervisor(scenario: Scenario, proto: Protocol):
    from controllers import steering
    from emulator.nodes.supervisor import SupervisorLogic

    cfg = scenario.supervisor
    mech = scenario.plant.mechanics
    _, motor = _nominal_motor()
    rack_to_motor = mech.G / mech.r_p  # rad of motor per m of rack
    wheel_to_motor = mech.motor_per_wheel_ratio
    j_total = 2.0 * motor.J + mech.M_r / rack_to_motor**2 + 2.0 * mech.J_fw / wheel_to_motor**2
    try:
        gains = steering.design(
            j_total,
            motor.torque_constant_nm_per_a,
            scenario.tick_s,
            cfg.speed_bandwidth_hz,
            2.0 * cfg.current_limit_a,
            speed_limit_rad_s=cfg.max_speed_rad_s,
        )
    except ValueError as exc:  # a [supervisor] value the angle-loop design cannot use: the user's input
        raise UsageError(f"[supervisor]: {exc}") from None
    shaper = steering.ReferenceShaper(
        steering.ReferenceShaperConfig(
            tick_s=scenario.tick_s,
            max_rate_rad_s=cfg.max_rate_rad_s or None,
            prefilter_s=cfg.prefilter_s,
        )
    )
    splitter = steering.DemandSplitter(transfer_s=cfg.transfer_duration_s, n_steps=cfg.transfer_steps)
    return SupervisorLogic(
        proto,
        scenario,
        steering.AngleController(gains),
        shaper,
        splitter,
        rack_to_motor,
        angle_from_encoder=scenario.io_per_tick > 1,
    )


def _steering_input(scenario: Scenario):
    from emulator.physics.environment import DoubleLaneChange, SteeringStep

    cfg = scenario.steering
    if cfg.kind == "hold":
        return lambda t, plant: (0.0, 0.0)
    if cfg.kind == "step":
        step = SteeringStep(t0_s=cfg.t0_s, angle_rad=math.radians(cfg.angle_deg))
        return lambda t, plant: step.steer(t)
    driver = DoubleLaneChange(
        speed_mps=scenario.plant.vehicle.speed_mps,
        steering_ratio=scenario.plant.mechanics.motor_per_wheel_ratio / cfg.ratio,
    )

    def dlc(t, plant):
        v = plant.vehicle_state()
        return driver.steer(t, v["x"], v["y"], v["psi"])

    return dlc


def build_plant(scenario: Scenario, proto: Protocol, out_dir: Path | None):
    from emulator.nodes.plant import PlantLogic
    from emulator.physics.environment import LoadProfile
    from emulator.physics.plant import Plant

    plant = Plant(scenario.plant, seed=scenario.seed)
    profile = LoadProfile.from_entries(
        [{"t": e.t_s, "motor": e.motor, "torque": e.torque_nm, "ramp_s": e.ramp_s} for e in scenario.load]
    )
    trace_path = Path(out_dir) / "trace.csv" if out_dir is not None else None
    load, on_gate_fault = profile.torques, None
    if scenario.load_semantics == "paper":
        from emulator.nodes.load_semantics import PaperLoadTransfer

        cfg = scenario.supervisor
        transfer = PaperLoadTransfer(profile.torques, cfg.transfer_duration_s, cfg.transfer_steps)
        load, on_gate_fault = transfer, transfer.note_gate_fault
    return PlantLogic(
        proto,
        scenario,
        plant,
        _steering_input(scenario),
        load,
        trace_path,
        rms_window_ticks(RMS_WINDOW_S, scenario.tick_s),
        on_gate_fault,
    )


def build_logic(name: str, scenario: Scenario, proto: Protocol, *, control=None, out_dir: Path | None = None):
    """The logic of node `name` (plant, ecu1, ecu2, supervisor, injector)."""
    if name == "plant":
        return build_plant(scenario, proto, out_dir)
    if name in ("ecu1", "ecu2"):
        return build_ecu(int(name[-1]), scenario, proto)
    if name == "supervisor":
        return build_supervisor(scenario, proto)
    if name == "injector":
        from emulator.nodes.injector import InjectorLogic

        return InjectorLogic(proto, scenario, control)
    raise ValueError(f"no logic for node {name!r}")
