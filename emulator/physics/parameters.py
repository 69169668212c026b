"""Every default value of the plant, with its unit and where it comes from.

All parameters are frozen dataclasses; :func:`plant_params_from_tables` builds them from the plain dicts
of a scenario's TOML tables (``[motor1]``, ``[motor2]``, ``[inverter]``, ``[mechanics]``, ``[vehicle]``,
``[sensors]``, ``[plant]``) and rejects unknown keys.

Sources
-------
* paper: Liu et al., Machines 2026, 14, 495 (docs/paper.md) (R = 0.958 ohm, Lq = 3.95e-4 H, the 45 deg -> 720 deg angle
  step, 10/20 Nm load steps at the motor, 25-40 A current peaks, 60 km/h).
* chosen: a value the paper does not give, chosen so that the paper's operating points exist; the reason is
  on the field.
* textbook: Rajamani, *Vehicle Dynamics and Control* (linear bicycle model, typical passenger-car data);
  Pacejka, *Tyre and Vehicle Dynamics* (pneumatic trail, Fiala brush model).

Consistency calculation (the operating points exist within ``vdc``)
------------------------------------------------------------------
Torque constant: ``Kt = 1.5 p psi_f = 1.5 * 4 * 0.125 = 0.75 N m/A`` (with Ld = Lq). The paper's loads at the
motor: 10 Nm per motor in dual mode -> iq = 13.3 A; 20 Nm on the healthy motor after a fault -> iq = 26.7 A
(irms = |i_dq|/sqrt(2) = 18.9 A), so transient peaks of 25-40 A lie between the steady states and the
limit ``rated_current_a = 40 A`` (30 N m peak torque).

Speed: the 720 deg (12.57 rad) motor step "within a few hundred ms" with a triangular speed profile over
0.3 s needs a peak motor speed of about 2 * 12.57 / 0.3 = 84 rad/s, i.e. omega_e = 4 * 84 = 335 rad/s
(53 Hz electrical).

Voltage needed at the worst corner (40 A, 84 rad/s, id = 0)::

    vq = R iq + omega_e psi_f = 0.958 * 40 + 335 * 0.125 = 38.3 + 41.9 = 80.2 V
    vd = -omega_e Lq iq      = -335 * 3.95e-4 * 40          = -5.3 V
    |v| = 80.4 V  ->  vdc >= sqrt(3) |v| = 139 V   (linear range of SVPWM: |v| <= vdc/sqrt(3))

At the steady single-motor 20 N m point (26.7 A, 84 rad/s): |v| = 67.7 V -> 117 V. So ``vdc = 150 V`` leaves
8 % margin at the worst corner and 28 % at the steady point. The paper's R = 0.958 ohm rules out a 12 V or
48 V link: at 48 V the SVPWM limit is 27.7 V, less than the resistive drop alone at 40 A (38.3 V).

Electrical time constant tau_e = Lq / R = 0.41 ms; with the 0.75 mismatch on R and L it is unchanged (both
scale), the DC gain 1/R rises by 4/3. The PWM period at 20 kHz (50 us) is 0.12 tau_e, so a period-averaged
model with an exact exponential step per period is accurate.

Kinematics (same sign and zero as the supervisor's motor_angle_ref): at zero gear twist
``theta_m = G X_r / r_p`` and the rigid tie rods give ``delta_f = X_r / r_L``, so
``delta_f = theta_m r_p / (G r_L) = theta_m / 256``: 720 deg at the motor is 2.81 deg at the wheels, the
45 deg steering-wheel step gives 2.81 deg (overall steering ratio 16, a typical passenger-car value), and
the supervisor's ratio 16 steering wheel -> motor holds by construction.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

__all__ = [
    "MotorParams",
    "InverterParams",
    "MechanicsParams",
    "VehicleParams",
    "SensorParams",
    "PlantParams",
    "PER_MOTOR_SENSOR_KEYS",
    "DivergenceBounds",
    "plant_params_from_tables",
    "STEERING_WHEEL_TO_MOTOR_RATIO",
]

#: motor angle ref = 16 * steering-wheel angle (45 deg -> 720 deg, paper section 5).
STEERING_WHEEL_TO_MOTOR_RATIO = 16.0


@dataclass(frozen=True)
class MotorParams:
    """One PMSM (paper eqs. 3-4, 6-7), SI units."""

    R: float = 0.958  #: stator phase resistance, ohm (paper)
    Ld: float = 3.95e-4  #: d-axis inductance, H (chosen = Lq: surface PM, the paper uses Kt*i and id = 0)
    Lq: float = 3.95e-4  #: q-axis inductance, H (paper)
    psi_f: float = 0.125  #: PM flux linkage, Wb (chosen: Kt = 1.5 p psi_f = 0.75 N m/A, see module doc;
    #: a Kt tolerance between the motors is [motor1] psi_f / [motor2] psi_f: `sbw-hil paper`'s seeds draw
    #: +-3 % on each, chosen as a matched pair from one production lot)
    pole_pairs: int = 4  #: pole pairs (chosen: common for EPS/SBW motors, 53 Hz electrical at 84 rad/s)
    J: float = 1.0e-3  #: rotor inertia, kg m^2 (chosen: order of catalogue servo PMSMs of 20-30 N m peak)
    B: float = 1.0e-3  #: rotor viscous damping, N m s/rad (chosen: 0.08 N m at 84 rad/s, ~1 % of load)
    rated_current_a: float = 40.0  #: peak phase-current rating, A (chosen: the paper's 40 A peaks)

    def __post_init__(self) -> None:
        for name in ("R", "Ld", "Lq", "psi_f", "J", "rated_current_a"):
            _require_positive(f"motor.{name}", getattr(self, name))
        _require_finite_nonneg("motor.B", self.B)
        pole_pairs = self.pole_pairs
        if isinstance(pole_pairs, bool) or not isinstance(pole_pairs, int) or pole_pairs < 1:
            if not (isinstance(pole_pairs, float) and pole_pairs.is_integer() and pole_pairs >= 1):
                raise ValueError(f"motor.pole_pairs must be a positive integer, got {pole_pairs!r}")

    @property
    def torque_constant_nm_per_a(self) -> float:
        """Kt = 1.5 p psi_f (amplitude-invariant Park, id = 0)."""
        return 1.5 * self.pole_pairs * self.psi_f

    def scaled(self, factor: float) -> MotorParams:
        """The paper's mismatch: J, R, Ld and Lq times ``factor`` (0.75 in the paper)."""
        return replace(self, J=self.J * factor, R=self.R * factor, Ld=self.Ld * factor, Lq=self.Lq * factor)


@dataclass(frozen=True)
class InverterParams:
    """B6 bridge on a stiff DC link."""

    vdc: float = 150.0  #: DC-link voltage, V (chosen: see the consistency calculation)
    pwm_hz: float = 20000.0  #: PWM (carrier) frequency, Hz (chosen: usual automotive, inaudible)
    dead_time_s: float = 0.0  #: switch-level mode only: both gates low after each edge, s
    switching_max_step_s: float = 1.0e-6  #: switch-level mode: longest electrical step, s
    switching_edge_step_s: float = 2.0e-7  #: switch-level mode: first step after every gate edge, s
    rated_current_a: float = 80.0  #: peak phase-current rating of the power stage, A (chosen: MOSFET B6
    #: bridges for 30 N m / 40 A peak EPS motors are rated about 2x the motor's peak, e.g. 80-100 A parts)
    overcurrent_trip_a: float = 80.0  #: gate driver's overcurrent comparator threshold on any phase shunt, A
    #: (chosen: the power stage's rating; 2x the motor's 40 A peak, so the paper's 25-40 A peaks never trip,
    #: below the 3-4x peak current at which a ferrite/NdFeB servo motor risks demagnetisation)
    overcurrent_trip_s: float = 5.0e-6  #: deglitch time the current must stay above the threshold, s
    #: (chosen: gate-driver ICs such as TI DRV8353 / Infineon 6EDL7141 offer 1-8 us; the plant checks at the
    #: end of every substep, so the effective delay is one substep, 50 us at 20 kHz)

    def __post_init__(self) -> None:
        for name in (
            "vdc",
            "pwm_hz",
            "switching_max_step_s",
            "switching_edge_step_s",
            "rated_current_a",
            "overcurrent_trip_a",
            "overcurrent_trip_s",
        ):
            _require_positive(f"inverter.{name}", getattr(self, name))
        _require_finite_nonneg("inverter.dead_time_s", self.dead_time_s)
        if self.dead_time_s >= 0.25 / self.pwm_hz:
            raise ValueError("inverter.dead_time_s must be below a quarter of the PWM period")


@dataclass(frozen=True)
class MechanicsParams:
    """Reduction gears, rack and front wheels (paper eqs. 7-9); rigid tie rods (delta_f = X_r / r_L)."""

    G: float = 16.0  #: reduction ratio motor -> pinion (chosen, with r_p and r_L: overall ratio 256)
    r_p: float = 0.0075  #: pinion pitch radius, m (chosen: typical 7-9 mm)
    K_m1: float = 200.0  #: gear stiffness of motor 1 at the motor shaft, N m/rad (chosen: 0.1 rad at 20 N m)
    K_m2: float = 200.0  #: gear stiffness of motor 2, N m/rad
    c_m1: float = 0.2  #: gear damping of motor 1 at the motor shaft, N m s/rad (chosen: zeta ~ 0.2 of the
    #: anti-phase mode sqrt(K/J) = 447 rad/s; the paper's eq. 7 has none, set 0 to drop it)
    c_m2: float = 0.2  #: gear damping of motor 2, N m s/rad
    backlash_m1_rad: float = 0.0  #: total backlash of motor 1's reduction gear at the motor shaft, rad
    #: (default 0: eq. 7 has none. A real figure: 10-20 arcmin at the gear output of a standard worm or
    #: planetary stage, e.g. 0.2-0.4 deg, times G = 16 at the motor shaft: 0.05-0.1 rad; inside it the
    #: teeth do not touch, no spring and no damper)
    backlash_m2_rad: float = 0.0  #: total backlash of motor 2's gear at the motor shaft, rad
    M_r: float = 2.0  #: rack mass, kg (chosen: typical 1.5-3 kg)
    B_r: float = 300.0  #: rack viscous damping, N s/m (chosen)
    F_r: float = 200.0  #: rack Coulomb friction, N (chosen: typical 100-400 N)
    J_fw: float = 1.0  #: one front wheel's inertia about its kingpin, kg m^2 (textbook 0.7-1.5)
    B_fw: float = 5.0  #: kingpin viscous damping per wheel, N m s/rad (chosen)
    T_fw: float = 5.0  #: kingpin Coulomb friction torque per wheel, N m (chosen)
    r_L: float = 0.12  #: steering-arm length (kingpin offset of the tie rod), m (chosen: 0.1-0.15 m)
    friction_speed_mps: float = (
        0.002  #: rack speed scale of the smooth friction F tanh(v / v_s), m/s (chosen:
    )
    #: 5 % of the rack speed at 84 rad/s motor speed; keeps the friction slope stiff but integrable)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("G", "r_p", "K_m1", "K_m2", "M_r", "J_fw", "r_L", "friction_speed_mps"):
                _require_positive(f"mechanics.{f.name}", value)
            else:
                _require_finite_nonneg(f"mechanics.{f.name}", value)

    @property
    def motor_per_wheel_ratio(self) -> float:
        """theta_m / delta_f at zero twist = G r_L / r_p (256 by default)."""
        return self.G * self.r_L / self.r_p


@dataclass(frozen=True)
class VehicleParams:
    """Linear single-track (bicycle) model at constant forward speed (Rajamani ch. 2)."""

    speed_mps: float = 60.0 / 3.6  #: forward speed, m/s (paper: 60 km/h)
    mass_kg: float = 1500.0  #: vehicle mass, kg (textbook mid-size car)
    yaw_inertia_kgm2: float = 2500.0  #: yaw moment of inertia, kg m^2 (textbook)
    a_m: float = 1.2  #: CG to front axle, m (textbook)
    b_m: float = 1.4  #: CG to rear axle, m (textbook)
    C_f: float = 100000.0  #: front axle cornering stiffness, N/rad (textbook, both tyres)
    C_r: float = 110000.0  #: rear axle cornering stiffness, N/rad (textbook, both tyres)
    trail_m: float = 0.04  #: pneumatic trail at zero slip, m (Pacejka: 1/6 of a ~0.24 m contact patch)
    mu: float = 1.0  #: road friction coefficient (dry asphalt), sets where the trail reaches zero
    width_m: float = 1.8  #: vehicle width, m (sets the ISO 3888-1 lane widths)
    min_speed_mps: float = 0.5  #: below this the lateral dynamics and the aligning moment are off

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("speed_mps", "min_speed_mps"):
                _require_finite_nonneg(f"vehicle.{f.name}", value)
            else:
                _require_positive(f"vehicle.{f.name}", value)

    @property
    def front_axle_load_n(self) -> float:
        return self.mass_kg * 9.81 * self.b_m / (self.a_m + self.b_m)

    @property
    def sliding_slip_angle_rad(self) -> float:
        """Fiala brush model: full sliding at tan(alpha) = 3 mu Fz / C; the pneumatic trail shrinks linearly
        from ``trail_m`` at zero slip to zero there (Pacejka's linear trail approximation)."""
        return math.atan(3.0 * self.mu * self.front_axle_load_n / self.C_f)


@dataclass(frozen=True)
class SensorParams:
    """What the ECUs and the supervisor get. Defaults are ideal (noise-free, no quantisation).

    ``[sensors]`` holds the values both motors share; its sub-tables ``[sensors.motor1]`` and
    ``[sensors.motor2]`` override any of :data:`PER_MOTOR_SENSOR_KEYS` for one motor only (each motor has its
    own shunts, amplifiers and encoder on a real dual-motor rack). Real figures for an asymmetry study
    (the defaults stay ideal so that a scenario without the keys is unchanged):

    * ``current_gain``: 1 + gain error of shunt and amplifier. A 1 % shunt (e.g. Vishay WSLP2726,
      +-1 %) behind a current-sense amplifier with +-0.2 % gain error (TI INA240 datasheet) gives up to
      about +-1.2 % per phase, uncalibrated; an end-of-line calibration brings it to about +-0.2 %.
    * ``current_offset_a``: zero-current offset. The INA240's input offset of +-25 uV max across a
      0.5 mOhm shunt is +-50 mA (chosen shunt value: 0.5 mOhm keeps the loss at 40 A under 1 W); an ECU
      measures and subtracts it with the gates off at start-up, so what remains is a fraction of that.
    """

    current_shunts: int = 3  #: 2 (ia, ib measured, ic = -ia - ib) or 3
    current_offset_a: tuple[float, float, float] = (0.0, 0.0, 0.0)  #: per-shunt offset, A
    current_gain: tuple[float, float, float] = (1.0, 1.0, 1.0)  #: per-shunt gain (1 + gain error)
    current_noise_a: float = 0.0  #: white noise standard deviation per sample, A
    current_lsb_a: float = 0.0  #: ADC resolution, A (0 = no quantisation)
    encoder_counts_per_rev: int = 0  #: mechanical angle resolution, counts/rev (0 = ideal)
    speed_noise_rad_s: float = 0.0  #: standard deviation of the speed sample, rad/s
    rack_noise_m: float = 0.0  #: standard deviation of the rack position sample, m
    delta_f_noise_rad: float = 0.0  #: standard deviation of the front-wheel angle sample, rad

    def __post_init__(self) -> None:
        if self.current_shunts not in (2, 3):
            raise ValueError(f"sensors.current_shunts must be 2 or 3, got {self.current_shunts!r}")
        for name in ("current_offset_a", "current_gain"):
            try:
                value = tuple(float(v) for v in getattr(self, name))
            except (TypeError, ValueError):
                value = ()
            if len(value) != 3 or not all(math.isfinite(v) for v in value):
                raise ValueError(f"sensors.{name} must be three finite numbers, got {getattr(self, name)!r}")
            object.__setattr__(self, name, value)
        for name in (
            "current_noise_a",
            "current_lsb_a",
            "speed_noise_rad_s",
            "rack_noise_m",
            "delta_f_noise_rad",
        ):
            _require_finite_nonneg(f"sensors.{name}", getattr(self, name))
        if int(self.encoder_counts_per_rev) != self.encoder_counts_per_rev or self.encoder_counts_per_rev < 0:
            raise ValueError("sensors.encoder_counts_per_rev must be a non-negative integer")


#: the sensor keys one motor can override in ``[sensors.motor1]`` / ``[sensors.motor2]``
PER_MOTOR_SENSOR_KEYS = (
    "current_shunts",
    "current_offset_a",
    "current_gain",
    "current_noise_a",
    "current_lsb_a",
    "encoder_counts_per_rev",
    "speed_noise_rad_s",
)


@dataclass(frozen=True)
class DivergenceBounds:
    """Where the plant model stops describing a steering actuator: a state beyond any of these bounds (or a
    non-finite one) ends a run as incomplete, naming the tick and the quantity. They are far outside every
    operating point of the paper, so only a broken scenario (an absurd load, a diverging controller) gets
    there; they are not protection (that is the gate driver's overcurrent trip, ``InverterParams``)."""

    max_phase_current_a: float = 1000.0  #: |i_d, i_q| amplitude, A (chosen: 25x the motor's peak rating; far
    #: above the +-327 A the sense frames can carry: no real power stage survives it)
    max_motor_speed_rad_s: float = (
        1000.0  #: |omega_m|, rad/s (chosen: about 9,500 rpm, 5.8x the no-load speed
    )
    #: vdc / (sqrt(3) p psi_f) = 173 rad/s and beyond the +-655 rad/s of the sense frames)
    max_rack_travel_m: float = (
        0.25  #: |X_r|, m (chosen: a passenger-car rack travels about +-0.08 m; the model
    )
    #: has no end stops, so past 0.25 m the rack has left any steering gear housing)

    def __post_init__(self) -> None:
        for f in fields(self):
            _require_positive(f"bounds.{f.name}", getattr(self, f.name))


#: the finest integration substep accepted, s (200 substeps per 20 kHz PWM period; the switching model
#: places the PWM edges exactly anyway)
MIN_SUBSTEP_S = 2.5e-7


@dataclass(frozen=True)
class PlantParams:
    """Everything the plant needs. ``model`` is "averaged" (PWM-period averaged legs) or "switching"
    (carrier comparison, the reference)."""

    motor1: MotorParams = field(default_factory=MotorParams)
    motor2: MotorParams = field(default_factory=MotorParams)
    inverter: InverterParams = field(default_factory=InverterParams)
    mechanics: MechanicsParams = field(default_factory=MechanicsParams)
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    sensors: SensorParams = field(default_factory=SensorParams)
    #: motor 1's / motor 2's sensors: ``sensors`` with the overrides of ``[sensors.motor1]`` /
    #: ``[sensors.motor2]`` (None = exactly ``sensors``)
    sensors1: SensorParams | None = None
    sensors2: SensorParams | None = None
    substep_s: float = 50e-6  #: fixed integration substep, s (one PWM period at 20 kHz)
    model: str = "averaged"
    bounds: DivergenceBounds = field(default_factory=DivergenceBounds)  #: where a run counts as diverged

    def __post_init__(self) -> None:
        _require_positive("plant.substep_s", self.substep_s)
        if self.substep_s < MIN_SUBSTEP_S:  # 1e-31 s gave 1e28 substeps per tick: an integer overflow
            raise ValueError(f"plant.substep_s must be >= {MIN_SUBSTEP_S:g} s, got {self.substep_s!r}")
        if self.model not in ("averaged", "switching"):
            raise ValueError(f"plant.model must be 'averaged' or 'switching', got {self.model!r}")

    def motor_sensors(self, index: int) -> SensorParams:
        """The sensors of motor 1 or 2 (the shared ``sensors`` unless that motor overrides them)."""
        own = self.sensors1 if index == 1 else self.sensors2 if index == 2 else None
        if index not in (1, 2):
            raise ValueError(f"motor must be 1 or 2, got {index!r}")
        return own if own is not None else self.sensors

    def motor(self, index: int) -> MotorParams:
        """Motor 1 or 2."""
        if index == 1:
            return self.motor1
        if index == 2:
            return self.motor2
        raise ValueError(f"motor must be 1 or 2, got {index!r}")


_TABLES: dict[str, type] = {
    "motor1": MotorParams,
    "motor2": MotorParams,
    "inverter": InverterParams,
    "mechanics": MechanicsParams,
    "vehicle": VehicleParams,
    "sensors": SensorParams,
}
_PLANT_KEYS = ("substep_s", "model")


def plant_params_from_tables(tables: Mapping[str, Mapping[str, Any]]) -> PlantParams:
    """Build :class:`PlantParams` from plain dicts, e.g. the scenario's TOML tables.

    ``tables`` maps table names (``motor1``, ``motor2``, ``inverter``, ``mechanics``, ``vehicle``,
    ``sensors``, ``plant``) to dicts of field values; missing tables and keys take the defaults; the
    ``plant`` table holds ``substep_s`` and ``model``. An unknown table or key raises ValueError naming it
    and the allowed ones.
    """
    allowed_tables = sorted([*_TABLES, "plant"])
    for name in tables:
        if name not in allowed_tables:
            raise ValueError(f"unknown parameter table {name!r}; allowed: {', '.join(allowed_tables)}")
    built: dict[str, Any] = {}
    shared_sensors = dict(tables.get("sensors", {}))
    per_motor = {m: shared_sensors.pop(m, None) for m in ("motor1", "motor2")}
    for name, cls in _TABLES.items():
        built[name] = _build(cls, name, shared_sensors if name == "sensors" else tables.get(name, {}))
    for index, (m, overrides) in enumerate(per_motor.items(), start=1):
        if overrides is None:
            continue
        if not isinstance(overrides, Mapping):
            raise ValueError(f"[sensors.{m}] must be a table of sensor keys")
        for key in overrides:
            if key not in PER_MOTOR_SENSOR_KEYS:
                raise ValueError(
                    f"unknown key {key!r} in [sensors.{m}]; allowed: {', '.join(PER_MOTOR_SENSOR_KEYS)}"
                )
        own = _build(SensorParams, f"sensors.{m}", {**shared_sensors, **overrides})
        built[f"sensors{index}"] = own
    plant_table = dict(tables.get("plant", {}))
    for key in plant_table:
        if key not in _PLANT_KEYS:
            raise ValueError(f"unknown key {key!r} in [plant]; allowed: {', '.join(_PLANT_KEYS)}")
    if "substep_s" in plant_table:
        plant_table["substep_s"] = _number("plant.substep_s", plant_table["substep_s"])
    return PlantParams(**built, **plant_table)


def _build(cls: type, table: str, values: Mapping[str, Any]):
    names = [f.name for f in fields(cls)]
    kwargs = {}
    for key, value in values.items():
        if key not in names:
            raise ValueError(f"unknown key {key!r} in [{table}]; allowed: {', '.join(names)}")
        kwargs[key] = value
    for f in fields(cls):
        if f.name in kwargs and f.type in ("float", float):
            kwargs[f.name] = _number(f"{table}.{f.name}", kwargs[f.name])
    try:
        return cls(**kwargs)
    except ValueError as exc:  # the dataclass names its keys "motor.R": say which motor
        prefix = "motor." if cls is MotorParams else f"{table.split('.')[0]}."
        text = str(exc)
        raise ValueError(f"{table}.{text[len(prefix) :]}" if text.startswith(prefix) else text) from None


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    return float(value)


def _require_positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite positive number, got {value!r}")


def _require_finite_nonneg(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise ValueError(f"{name} must be a finite non-negative number, got {value!r}")
