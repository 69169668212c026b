"""The typed tables of a scenario: frozen dataclasses whose fields and defaults are the TOML keys and
defaults of `[steering]`, `[supervisor]`, `[ecu]`, `[bench]`, `[[load]]` and `[[faults]]`, and the allowed
values of the top-level choices. `emulator.scenario` validates a file into them."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from emulator.physics.parameters import STEERING_WHEEL_TO_MOTOR_RATIO

CONTROLLERS = ("pi", "stsmc", "hinf", "sade-stsmc")
COUPLINGS = ("none", "pid", "fuzzy-pid")
ISOLATIONS = ("oracle", "detected")
CLOCKS = ("lockstep", "realtime")
#: what happens to the external loads at a gate fault: "shaft" (ours: they stay on each motor's shaft, the
#: supervisor moves the current demand) or "paper" (the paper's: the loads themselves follow eq. 10 from
#: the faulty motor to the healthy one, faulty to 0 and healthy to the sum)
LOAD_SEMANTICS = ("shaft", "paper")
STEERING_KINDS = ("step", "dlc", "hold")
STSMC_DISCRETISATIONS = ("explicit", "implicit")
GATE_FAULT = "gate_open"
FRAME_FAULTS = ("frame_drop", "frame_corrupt", "frame_wrong_value", "frame_delay", "frame_repeat")
NODE_FAULTS = ("node_kill", "node_freeze")
FAULT_KINDS = (GATE_FAULT, *FRAME_FAULTS, *NODE_FAULTS)
SWITCHES = ("S1", "S2", "S3", "S4", "S5", "S6")
#: a whole open leg (both switches of a phase) as one fault target: `switch = "leg_b"` = S3 and S4
LEGS: dict[str, tuple[str, str]] = {"leg_a": ("S1", "S2"), "leg_b": ("S3", "S4"), "leg_c": ("S5", "S6")}

#: top-level scalar keys: name -> default
TOP_DEFAULTS: dict[str, Any] = {
    "name": "unnamed",
    "description": "",
    "duration_s": 1.0,
    "tick_s": 1e-3,
    "seed": 0,
    "controller": "sade-stsmc",
    "coupling": "fuzzy-pid",
    "isolation": "detected",
    "clock": "lockstep",
    "load_semantics": "shaft",
}
PHYSICS_TABLES = ("motor1", "motor2", "inverter", "mechanics", "vehicle", "sensors", "plant")


@dataclass(frozen=True)
class SteeringConfig:
    """`[steering]`: the driver's steering-wheel input."""

    kind: str = "step"  #: "step" (t0_s, angle_deg), "dlc" (ISO 3888-1 with a driver model), "hold"
    t0_s: float = 0.0  #: step time, s
    angle_deg: float = 45.0  #: steering-wheel step height, deg (45 deg = 720 deg at the motor)
    ratio: float = STEERING_WHEEL_TO_MOTOR_RATIO  #: motor angle / steering-wheel angle


@dataclass(frozen=True)
class SupervisorConfig:
    """`[supervisor]`: the angle cascade, the E2E watch of the ECUs and the load transfer."""

    status_timeout_ticks: int = 10  #: ECU status E2E timeout before the ECU is declared lost, ticks
    transfer_steps: int = 11  #: logarithmic load transfer steps (paper eq. 10: n = 11)
    transfer_duration_s: float = 0.05  #: time over which the transfer runs, s (paper: 0.15 -> 0.2 s)
    speed_bandwidth_hz: float = 20.0  #: motor speed loop crossover of the angle cascade, Hz
    max_speed_rad_s: float = 150.0  #: motor speed limit of the angle cascade, rad/s
    max_rate_rad_s: float = 0.0  #: rate limit of the motor angle reference, rad/s (0 = none)
    prefilter_s: float = 0.0  #: first-order prefilter of the motor angle reference, s (0 = none)
    current_limit_a: float = 40.0  #: q-current demand limit per motor, A (the motors' peak rating)


@dataclass(frozen=True)
class EcuConfig:
    """`[ecu]`: both motor ECUs."""

    command_timeout_ticks: int = 10  #: SUP_MotorCmd E2E timeout -> all gates off, ticks
    peer_timeout_ticks: int = 5  #: peer status timeout -> coupling off (hold before that), ticks
    detector: bool = True  #: run the open-switch detector on the sampled currents
    #: d-axis leg-test current after a handover (tells an open leg from one open switch), A; 0 = off
    leg_test_current_a: float = 0.0
    stsmc_discretisation: str = "explicit"  #: "explicit" (the paper's sat(s/phi) form) or "implicit"
    #: rate of the plant I/O (sense in, duties out) and of the current law, Hz; a whole multiple of the CAN
    #: rate 1/tick_s (1/tick_s = the single-rate bench); 0 = the default, the PWM rate `inverter.pwm_hz`
    #: (resolved when loaded)
    current_loop_hz: float = 0.0
    #: PI only: back-calculation anti-windup against the inverter's voltage limit (false = the textbook PI
    #: without it, the paper-like baseline)
    pi_anti_windup: bool = True
    #: PI only: closed-loop current bandwidth, Hz (0 = the common target current_loop_hz / 20 of every law)
    pi_bandwidth_hz: float = 0.0
    #: stsmc / sade-stsmc only: the super-twisting gains gamma (A^0.5/s) and beta (A/s^2) of both axes;
    #: 0 = the kind's own (stsmc: the stability floor; sade-stsmc: the stored SADE-tuned gains)
    stsmc_gamma: float = 0.0
    stsmc_beta: float = 0.0


@dataclass(frozen=True)
class BenchConfig:
    """`[bench]`: how the bench runs the nodes."""

    #: lockstep: wall time a node waits for a frame the scenario says will come before it gives up, holds
    #: the input and reports the run not reproducible (an unscheduled absence: a crashed node, a lost frame
    #: no fault scheduled); frames a fault removes are never waited for
    lockstep_timeout_s: float = 10.0
    #: lockstep with every node a thread (`virtual`, `local`): all the bench's threads on one CPU, the least
    #: loaded (a hand-off between threads across CPUs costs several times one on a CPU); false: the OS places
    #: them (`emulator.runner.onecpu`)
    lockstep_one_cpu: bool = True
    #: realtime: a plant this many ticks or more behind a deadline (a stalled host) slips its clock by the
    #: lateness instead of running the missed ticks back to back (emulator.runner.clock; counted in
    #: nodes.json `clock_slips`); 0 = never slip, always catch up. 2: a catch-up burst stays shorter than
    #: the plant's 3-tick duty watchdog
    realtime_slip_after_ticks: float = 2.0
    max_duration_s: float = 3600.0  #: the longest duration_s accepted, s (a typo such as 1e9 is refused)


@dataclass(frozen=True)
class LoadStep:
    """One `[[load]]` entry: an external load torque on one motor or both, ramped in over `ramp_s`."""

    t_s: float  #: start time, s (key `t`)
    motor: int | str  #: 1, 2 or "both"
    torque_nm: float  #: load torque at the motor shaft, N m
    ramp_s: float = 0.0  #: ramp time, s (0 = a step)


@dataclass(frozen=True)
class FaultSpec:
    """One `[[faults]]` entry. Which optional fields a kind uses: gate_open `motor`, `switches`;
    frame_* `message`, `duration_s` (0 = one frame), `delay_ticks` (frame_delay), `signal`, `value`
    (frame_wrong_value); node_kill / node_freeze `node`, `duration_s` (freeze)."""

    t_s: float  #: when, s (key `t`); after the end of the run it never happens
    kind: str
    motor: int | None = None
    switches: tuple[str, ...] = ()
    message: str | None = None
    node: str | None = None
    duration_s: float = 0.0
    delay_ticks: int = 1
    signal: str | None = None
    value: float | None = None

    @property
    def is_gate_fault(self) -> bool:
        return self.kind == GATE_FAULT

    @property
    def is_frame_fault(self) -> bool:
        return self.kind in FRAME_FAULTS

    @property
    def is_node_fault(self) -> bool:
        return self.kind in NODE_FAULTS


def _field_defaults(cls: type) -> dict[str, Any]:
    return {f.name: f.default for f in fields(cls)}


#: the bench tables: TOML table name -> its dataclass
BENCH_TABLES: dict[str, type] = {
    "steering": SteeringConfig,
    "supervisor": SupervisorConfig,
    "ecu": EcuConfig,
    "bench": BenchConfig,
}
LOAD_ENTRY_KEYS = ("t", "motor", "torque_nm", "ramp_s")
FAULT_KEYS = {"t", "kind", "motor", "switch", "switches", "message", "node", "duration_s"} | {
    "delay_ticks",
    "signal",
    "value",
}
