"""The plant as a whole: two inverter-fed PMSMs with gate faults on one rack, wheels and vehicle.

The plant node calls :meth:`Plant.step` once per bench tick with the duty commands it received; inside, the
plant integrates with a fixed substep (``PlantParams.substep_s``, one PWM period by default), inputs held.

Trace semantics (:meth:`Plant.trace_values`): state columns (currents, angles, speeds, rack, vehicle,
``torque``, ``load_torque``, ``fault``) are the state at :attr:`Plant.t_s`; the voltage columns
(``vd vq va vb vc``) and ``torque_avg`` / ``gear_torque_avg`` are averages over the last :meth:`step`. The
node wants "row k = state at t_k + averages over [t_k, t_k+1)": read the state before the step and the
averages after it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from types import ModuleType

import numpy as np

from emulator.physics import kernels as compiled_kernels
from emulator.physics import mechanics
from emulator.physics.parameters import DivergenceBounds, MotorParams, PlantParams
from emulator.physics.sensors import MotorSample, MotorSensors, VehicleSample, VehicleSensors

ALL_GATES = 0x3F
S_TRIPPED_1 = compiled_kernels.S_TRIPPED_1
S_OVER_LIMIT_1 = compiled_kernels.S_OVER_LIMIT_1
S_NOT_FINITE = compiled_kernels.S_NOT_FINITE
S_BEYOND_BOUNDS = compiled_kernels.S_BEYOND_BOUNDS
_MAX_PWM_PERIODS_PER_SUBSTEP = 16  # switch-level edge buffer: 12 edges per period, 256 slots


#: `tuple.__new__(MotorSample, values)`: a sample without the named tuple's Python-level `__new__` frame
_tuple_new = tuple.__new__


def _check_number(name: str, value, what: str, positive: bool = False) -> None:
    """Raise ValueError unless value is a finite (positive) real number (ints and numpy floats allowed)."""
    ok = (
        not isinstance(value, bool)
        and isinstance(value, (int, float, np.floating, np.integer))
        and math.isfinite(value)
        and (value > 0 or not positive)
    )
    if not ok:
        raise ValueError(f"{name} must be {what}, got {value!r}")


class PlantDiverged(FloatingPointError):
    """The plant state became non-finite or left :class:`DivergenceBounds`; ``quantity`` names the trace
    column (``m1_iq``, ``rack_x``, ...) and ``value`` its value; the state is restored to before the step."""

    def __init__(self, quantity: str, value: float, limit: float | None, t_s: float) -> None:
        self.quantity, self.value, self.limit, self.t_s = quantity, value, limit, t_s
        where = f"beyond +-{limit:g}" if limit is not None and math.isfinite(value) else "not finite"
        super().__init__(f"{quantity} = {value:.6g} ({where}) in the step from t = {t_s:.6f} s")


#: the Plant's float arrays that `kernels.advance` takes, in the order of its slots `kernels.PK_*` after the
#: three saved states (PK_SAVED_ELEC/MECH/VEH): packed into one array, each attribute then a view of it
_PACKED_ATTRIBUTES = (
    "_elec",
    "_mech",
    "_veh",
    "_motor",
    "_inv",
    "_duties",
    "_ext",
    "_Ad",
    "_Bd",
    "_mechp",
    "_vehp",
    "_acc",
    "_edges",
    "_work",
    "_trip",
    "_bounds",
)


def _packed(arrays: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """One float64 array holding copies of `arrays` one after the other, the int64 layout `kernels.advance`
    finds them by (offset, rows, columns per array; columns 0 for a 1-D one), and each one's view of it."""
    arena = np.zeros(sum(a.size for a in arrays))
    layout = np.zeros(3 * len(arrays), dtype=np.int64)
    views = []
    start = 0
    for slot, array in enumerate(arrays):
        if array.ndim not in (1, 2) or array.dtype != np.float64:
            raise ValueError(f"slot {slot}: only 1-D and 2-D float64 arrays are packed")
        view = arena[start : start + array.size].reshape(array.shape)
        view[...] = array
        layout[3 * slot : 3 * slot + 3] = (start, array.shape[0], array.shape[1] if array.ndim == 2 else 0)
        views.append(view)
        start += array.size
    return arena, layout, views


def _motor_row(motor: MotorParams) -> list[float]:
    return [motor.R, motor.Ld, motor.Lq, motor.psi_f, float(motor.pole_pairs), motor.J, motor.B]


class Plant:
    """Two-motor steer-by-wire plant. Deterministic for given parameters, seed and inputs.

    ``kernels`` selects the numerical kernels module: the compiled one (default) or
    :func:`emulator.physics._jit.reference_kernels` (the same code in plain Python).
    """

    def __init__(self, params: PlantParams, seed: int = 0, *, kernels: ModuleType | None = None):
        self.params = params
        self._k = kernels if kernels is not None else compiled_kernels
        self._switching = params.model == "switching"
        inv = params.inverter
        mp, vp = params.mechanics, params.vehicle
        self._motor = np.array([_motor_row(params.motor1), _motor_row(params.motor2)], dtype=float)
        self._inv = np.array(
            [
                inv.vdc,
                inv.pwm_hz,
                inv.dead_time_s,
                inv.switching_max_step_s,
                inv.switching_edge_step_s,
                inv.overcurrent_trip_a,
                inv.overcurrent_trip_s,
            ],
            dtype=float,
        )
        self._trip = np.zeros((2, compiled_kernels.N_TRIP))
        self._trip_time_s: list[float | None] = [None, None]
        self._mechp = np.array(
            [
                mp.G,
                mp.r_p,
                mp.r_L,
                mp.F_r,
                mp.T_fw,
                mp.friction_speed_mps,
                mp.K_m1,
                mp.K_m2,
                mp.c_m1,
                mp.c_m2,
                0.5 * mp.backlash_m1_rad,
                0.5 * mp.backlash_m2_rad,
            ],
            dtype=float,
        )
        self._vehp = np.array(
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
            ],
            dtype=float,
        )
        self._A, self._B = mechanics.continuous_matrices(params.motor1, params.motor2, mp)
        self._discrete: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._elec = np.zeros((2, 2))
        self._mech = np.zeros(compiled_kernels.N_MECH)
        self._veh = np.zeros(compiled_kernels.N_VEH)
        self._saved = (np.zeros((2, 2)), np.zeros(compiled_kernels.N_MECH), np.zeros(compiled_kernels.N_VEH))
        self._acc = np.zeros((2, compiled_kernels.N_ACC))
        self._unused_sums = np.zeros_like(self._acc)  # what `step` adds into when given no `sums`
        bounds = params.bounds
        self._bounds = np.array(
            [bounds.max_phase_current_a, bounds.max_motor_speed_rad_s, bounds.max_rack_travel_m], dtype=float
        )
        self._edges = np.zeros(compiled_kernels.EDGE_BUFFER)
        self._work = np.zeros(compiled_kernels.N_MECH)
        self._duties = np.zeros((2, 3))
        self._masks = np.zeros(2, dtype=np.int64)
        self._forced_open = [0, 0]
        self._pole_pairs = (params.motor1.pole_pairs, params.motor2.pole_pairs)
        self._ext = np.zeros(2)
        self._t = 0.0
        self._last_dt = -1.0
        self._last_split = (1, params.substep_s)
        # every float array `advance` takes, as views of one array (`kernels.PK_*`: one numba argument
        # instead of 19); the discretisation in use is copied into its slots when the step length changes
        self._Ad = np.eye(compiled_kernels.N_MECH)
        self._Bd = np.zeros((compiled_kernels.N_MECH, 3))
        self._arena, self._arena_layout, views = _packed(
            [*self._saved, *(getattr(self, name) for name in _PACKED_ATTRIBUTES)]
        )
        assert len(views) == compiled_kernels.N_PACKED
        self._saved = (views[0], views[1], views[2])
        for name, view in zip(_PACKED_ATTRIBUTES, views[3:]):
            setattr(self, name, view)
        seeds = np.random.SeedSequence(seed).spawn(3)
        self._sensors = (
            MotorSensors(
                params.motor_sensors(1), params.motor1.pole_pairs, np.random.default_rng(seeds[0]), self._k
            ),
            MotorSensors(
                params.motor_sensors(2), params.motor2.pole_pairs, np.random.default_rng(seeds[1]), self._k
            ),
        )
        self._vehicle_sensors = VehicleSensors(params.sensors, np.random.default_rng(seeds[2]))
        self._last_sample: list[MotorSample | None] = [None, None]
        self._discretisation(params.substep_s)

    # ------------------------------------------------------------------ inputs
    @property
    def t_s(self) -> float:
        """Plant time, s."""
        return self._t

    def set_gate_open(self, motor: int, open_mask: int) -> None:
        """Force gates of motor 1|2's inverter open from now on (bit0 = S1 ... bit5 = S6), OR-ed with
        earlier faults. S1/S2 are the upper/lower switch of phase a, S3/S4 of b, S5/S6 of c."""
        index = self._motor_index(motor)
        if (
            isinstance(open_mask, bool)
            or not isinstance(open_mask, (int, np.integer))
            or not (0 <= open_mask <= ALL_GATES)
        ):
            raise ValueError(f"open_mask must be an integer in 0..63 (bit0=S1 .. bit5=S6), got {open_mask!r}")
        self._forced_open[index] |= int(open_mask)

    def gate_open_mask(self, motor: int) -> int:
        """The gates of motor 1|2 forced open so far."""
        return self._forced_open[self._motor_index(motor)]

    def set_state(
        self,
        *,
        motor_angle_rad: float | None = None,
        motor_speed_rad_s: float | None = None,
        id_a: Sequence[float] | None = None,
        iq_a: Sequence[float] | None = None,
    ) -> None:
        """Place the plant at a consistent operating point: both motors at the same angle and speed with
        the rack at zero gear twist (and the wheels and vehicle at rest laterally); currents per motor."""
        ratio = self.params.mechanics.G / self.params.mechanics.r_p
        for name, value in (("motor_angle_rad", motor_angle_rad), ("motor_speed_rad_s", motor_speed_rad_s)):
            if value is not None and not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value!r}")
        if motor_angle_rad is not None:
            self._mech[0] = self._mech[2] = motor_angle_rad
            self._mech[4] = motor_angle_rad / ratio
        if motor_speed_rad_s is not None:
            self._mech[1] = self._mech[3] = motor_speed_rad_s
            self._mech[5] = motor_speed_rad_s / ratio
        for column, values in ((0, id_a), (1, iq_a)):
            if values is not None:
                values = [float(v) for v in values]
                if len(values) != 2 or not all(math.isfinite(v) for v in values):
                    raise ValueError("id_a / iq_a must be two finite currents (motor 1, motor 2)")
                self._elec[:, column] = values

    def step(
        self,
        duties1: Sequence[float],
        gate_enable1: bool,
        duties2: Sequence[float],
        gate_enable2: bool,
        ext_torque1_nm: float,
        ext_torque2_nm: float,
        dt_s: float,
        sums: np.ndarray | None = None,
    ) -> int:
        """Integrate ``dt_s`` seconds with the inputs held.

        ``duties1``/``duties2``: three duty cycles (phase a, b, c) in [0, 1]; ``gate_enableX`` False = all six
        gates of that inverter low for this step (diode rectifier); ``ext_torqueX_nm``: external load torque
        on motor X's shaft, N m, positive opposes positive rotation. The step is split into
        ``ceil(dt_s / substep_s)`` equal substeps. Bad inputs raise ValueError and integrate nothing; a
        non-finite state or one beyond ``params.bounds`` raises PlantDiverged (a FloatingPointError) and
        restores the state before the step. A gate driver whose overcurrent trip latched keeps its gates off.

        ``sums``: a (2, n) array (`new_step_average_sums`) the step's averages are added into, as
        :meth:`add_step_averages` does, in the same kernel call as the step and its divergence check (the
        plant node's io period). Returns 0, or the gate-driver bits of ``kernels.advance``
        (``S_TRIPPED_1 << m``: motor m+1 latched its overcurrent trip; ``S_OVER_LIMIT_1 << m``: its peak
        phase current is above the trip threshold): see :meth:`trip_summary`.
        """
        if sums is None:
            sums = self._unused_sums
        if not (type(dt_s) is float and 0.0 < dt_s < math.inf):
            _check_number("dt_s", dt_s, "a finite positive number of seconds", positive=True)
        d1a, d1b, d1c, d2a, d2b, d2c = self._checked_duties(duties1, duties2)
        if not (type(ext_torque1_nm) is float and -math.inf < ext_torque1_nm < math.inf):
            _check_number("ext_torque1_nm", ext_torque1_nm, "a finite number (N m)")
        if not (type(ext_torque2_nm) is float and -math.inf < ext_torque2_nm < math.inf):
            _check_number("ext_torque2_nm", ext_torque2_nm, "a finite number (N m)")
        forced = self._forced_open
        if dt_s == self._last_dt:
            n_sub, h = self._last_split
        else:
            n_sub = max(1, int(math.ceil(dt_s / self.params.substep_s - 1e-9)))
            h = dt_s / n_sub
            Ad, Bd = self._discretisation(h)
            self._Ad[...] = Ad  # into the arena (`advance` reads them there)
            self._Bd[...] = Bd
            self._last_dt, self._last_split = dt_s, (n_sub, h)
        # inputs, state copy, integration, checks and the averages' sum in one kernel call
        status = self._k.advance(
            d1a,
            d1b,
            d1c,
            forced[0] | (0 if gate_enable1 else ALL_GATES),
            d2a,
            d2b,
            d2c,
            forced[1] | (0 if gate_enable2 else ALL_GATES),
            float(ext_torque1_nm),
            float(ext_torque2_nm),
            n_sub,
            h,
            self._switching,
            self._t,
            self._arena,
            self._arena_layout,
            self._masks,
            sums,
        )
        if status:
            status = self._after_flagged_step(status, sums)
            if status:
                for i in (0, 1):
                    if status & (S_TRIPPED_1 << i) and self._trip_time_s[i] is None:
                        self._trip_time_s[i] = self._t + dt_s
        self._t += dt_s
        return status

    def _after_flagged_step(self, status: int, sums: np.ndarray) -> int:
        """A step the kernel flagged: raise PlantDiverged (state restored) for a diverged one, else return
        the trip bits. The kernel decides a bound with its own `math.hypot`; should Python's (which names
        the quantity) disagree in the last bit of the current amplitude, the step stands: bounds far outside
        every operating point are not worth a second decision."""
        diverged = None
        if status & S_NOT_FINITE:
            diverged = self._non_finite()
        elif status & S_BEYOND_BOUNDS:
            diverged = self._beyond_bounds(self.params.bounds)
            if diverged is None:
                np.add(sums, self._acc, out=sums)
                return self._trip_bits()
        if diverged is not None:
            self._elec[:] = self._saved[0]
            self._mech[:] = self._saved[1]
            self._veh[:] = self._saved[2]
            raise PlantDiverged(*diverged, self._t)
        return status

    def _trip_bits(self) -> int:
        """The gate-driver bits `kernels.advance` returns, of the present state."""
        bits = 0
        for i in (0, 1):
            if self._trip[i, 1]:
                bits |= S_TRIPPED_1 << i
            if self._trip[i, 2] > self.params.inverter.overcurrent_trip_a:
                bits |= S_OVER_LIMIT_1 << i
        return bits

    def _state_quantities(self):
        """(trace name, value) of every state the divergence check looks at."""
        for i in (0, 1):
            yield f"m{i + 1}_id", float(self._elec[i, 0])
            yield f"m{i + 1}_iq", float(self._elec[i, 1])
            yield f"m{i + 1}_theta_m", float(self._mech[2 * i])
            yield f"m{i + 1}_omega_m", float(self._mech[2 * i + 1])
        yield "rack_x", float(self._mech[4])
        yield "rack_v", float(self._mech[5])
        for name, value in zip(
            ("vehicle_vy", "yaw_rate", "vehicle_psi", "vehicle_y", "vehicle_x"), self._veh
        ):
            yield name, float(value)

    def _non_finite(self) -> tuple[str, float, None]:
        for name, value in self._state_quantities():
            if not math.isfinite(value):
                return name, value, None
        return "plant state", math.nan, None  # pragma: no cover - advance said non-finite

    def _beyond_bounds(self, bounds: DivergenceBounds) -> tuple[str, float, float] | None:
        elec = self._elec.tolist()  # Python floats: the same comparisons without numpy scalars (every step)
        mech = self._mech.tolist()
        for i in (0, 1):
            amplitude = math.hypot(elec[i][0], elec[i][1])
            if amplitude > bounds.max_phase_current_a:
                return f"m{i + 1}_current_amplitude", amplitude, bounds.max_phase_current_a
            speed = mech[2 * i + 1]
            if abs(speed) > bounds.max_motor_speed_rad_s:
                return f"m{i + 1}_omega_m", speed, bounds.max_motor_speed_rad_s
        if abs(mech[4]) > bounds.max_rack_travel_m:
            return "rack_x", mech[4], bounds.max_rack_travel_m
        return None

    def overcurrent_trip(self, motor: int) -> float | None:
        """Plant time (s) at the end of the step in which motor 1|2's gate driver latched its overcurrent
        trip (all gates off from then on), or None."""
        return self._trip_time_s[self._motor_index(motor)]

    def peak_phase_current(self, motor: int) -> float:
        """The largest |phase current| motor 1|2's overcurrent comparator has seen so far, A."""
        return float(self._trip[self._motor_index(motor), 2])

    def trip_summary(self) -> tuple[list[float | None], list[float]]:
        """`overcurrent_trip` and `peak_phase_current` of both motors (index 0: motor 1) in one call: the
        plant node checks them after every step."""
        return list(self._trip_time_s), self._trip[:, 2].tolist()

    # ------------------------------------------------------------------ outputs
    def currents(self, motor: int) -> tuple[float, float]:
        """True (id, iq) of motor 1|2, A."""
        i = self._motor_index(motor)
        return float(self._elec[i, 0]), float(self._elec[i, 1])

    def phase_currents(self, motor: int) -> tuple[float, float, float]:
        """True (ia, ib, ic) of motor 1|2 (inverse Park, amplitude-invariant), A."""
        i = self._motor_index(motor)
        i_d, i_q = self._elec[i].tolist()
        return self._k.dq_to_phase(self._pole_pairs[i] * float(self._mech[2 * i]), i_d, i_q)

    def motor_angle(self, motor: int) -> float:
        """Mechanical angle theta_m of motor 1|2, rad (unwrapped)."""
        return float(self._mech[2 * self._motor_index(motor)])

    def motor_speed(self, motor: int) -> float:
        """Mechanical speed of motor 1|2, rad/s."""
        return float(self._mech[2 * self._motor_index(motor) + 1])

    def electromagnetic_torque(self, motor: int) -> float:
        """1.5 p (psi_f iq + (Ld - Lq) id iq) at the present currents, N m."""
        m = self.params.motor(motor)
        i_d, i_q = self.currents(motor)
        return 1.5 * m.pole_pairs * (m.psi_f * i_q + (m.Ld - m.Lq) * i_d * i_q)

    def gear_torque(self, motor: int) -> float:
        """Torque the reduction gear takes from motor 1|2's shaft (eq. 7 plus damper), N m."""
        return float(self._k.gear_torque(self._motor_index(motor), self._mech, self._mechp))

    def rack(self) -> tuple[float, float]:
        """(X_r m, V_r m/s)."""
        return float(self._mech[4]), float(self._mech[5])

    def vehicle_state(self) -> dict[str, float]:
        """Lateral velocity vy (m/s), yaw rate r (rad/s), heading psi (rad), position X, Y (m)."""
        vy, r, psi, y, x = (float(v) for v in self._veh)
        return {"vy": vy, "yaw_rate": r, "psi": psi, "x": x, "y": y}

    def last_step_averages(self, motor: int) -> dict[str, float]:
        """Averages over the last step of motor 1|2: vd, vq, va, vb, vc (V), torque, gear_torque (N m)."""
        row = self._acc[self._motor_index(motor)]
        k = self._k
        return {
            "vd": float(row[k.A_VD]),
            "vq": float(row[k.A_VQ]),
            "va": float(row[k.A_VA]),
            "vb": float(row[k.A_VB]),
            "vc": float(row[k.A_VC]),
            "torque": float(row[k.A_TORQUE]),
            "gear_torque": float(row[k.A_GEAR]),
        }

    def step_average_columns(self) -> dict[str, int]:
        """Column of each `last_step_averages` key in the (2, n) arrays `add_step_averages` sums into."""
        k = self._k
        return {
            "vd": k.A_VD,
            "vq": k.A_VQ,
            "va": k.A_VA,
            "vb": k.A_VB,
            "vc": k.A_VC,
            "torque": k.A_TORQUE,
            "gear_torque": k.A_GEAR,
        }

    def new_step_average_sums(self) -> np.ndarray:
        """A zeroed (2 motors, n) float array for `add_step_averages`."""
        return np.zeros_like(self._acc)

    def add_step_averages(self, sums: np.ndarray) -> None:
        """Add the averages of the last step (both motors, every `last_step_averages` column) to `sums` in
        place: one array add per step instead of 14 dict updates (the same float64 additions in the same
        order, so the sums are bit-identical to adding `last_step_averages` values one by one)."""
        np.add(sums, self._acc, out=sums)

    def sense(self, motor: int) -> MotorSample:
        """Sensor sample of motor 1|2 at the present state (shunts, encoder, speed)."""
        i = self._motor_index(motor)
        sensors = self._sensors[i]
        # phase currents and sensor model in one kernel call (per motor and io period)
        reading = self._k.motor_sense(
            i, self._elec, self._mech, sensors.params, sensors.noisy, *sensors.next_noise()
        )
        sample = self._last_sample[i] = _tuple_new(MotorSample, reading)
        return sample

    def sense_with(self, motor: int, kernel, layout, out, tick: float, vdc_v: float) -> bool:
        """`sense(motor)` (the sample kept as the last one) through `kernel`, which takes `motor_sense`'s
        arguments, then `layout`, `out`, `tick`, `vdc_v` and the gate driver's trip line (1.0: tripped),
        and returns the sample's six values and a flag (`emulator.nodes.plant_kernel.sense_frame`: the
        sample and its frame in one compiled call). Returns the flag."""
        i = self._motor_index(motor)
        sensors = self._sensors[i]
        reading = kernel(
            i,
            self._elec,
            self._mech,
            sensors.params,
            sensors.noisy,
            *sensors.next_noise(),
            layout,
            out,
            tick,
            vdc_v,
            0.0 if self._trip_time_s[i] is None else 1.0,
        )
        self._last_sample[i] = _tuple_new(MotorSample, reading[:6])
        return reading[6]

    def vehicle_sense(self) -> VehicleSample:
        """Rack position, front wheel angle, vehicle speed, yaw rate, lateral position and heading."""
        rack_x = float(self._mech[4])
        return self._vehicle_sensors.sample(
            rack_x,
            rack_x / self.params.mechanics.r_L,
            self.params.vehicle.speed_mps,
            float(self._veh[1]),
            float(self._veh[3]),
            float(self._veh[2]),
        )

    def trace_values(self) -> dict[str, float]:
        """Trace columns the plant knows (the stable names of docs/contracts.md plus extras); see the module docstring."""
        rack_x, rack_v = self.rack()
        delta_f = rack_x / self.params.mechanics.r_L
        force, moment, alpha = self._k.front_tyre(delta_f, self._veh[0], self._veh[1], self._vehp)
        values = {
            "t": self._t,
            "rack_x": rack_x,
            "rack_v": rack_v,
            "delta_f": delta_f,
            "vehicle_x": float(self._veh[4]),
            "vehicle_y": float(self._veh[3]),
            "vehicle_psi": float(self._veh[2]),
            "yaw_rate": float(self._veh[1]),
            "vehicle_vy": float(self._veh[0]),
            "front_slip": float(alpha),
            "front_lateral_force": float(force),
            "aligning_moment": float(moment),
        }
        for motor in (1, 2):
            i = motor - 1
            pre = f"m{motor}_"
            m = self.params.motor(motor)
            i_d, i_q = self.currents(motor)
            ia, ib, ic = self.phase_currents(motor)
            avg = self.last_step_averages(motor)
            gear = self.gear_torque(motor)
            theta_m = self.motor_angle(motor)
            values.update(
                {
                    pre + "ia": ia,
                    pre + "ib": ib,
                    pre + "ic": ic,
                    pre + "id": i_d,
                    pre + "iq": i_q,
                    pre + "theta_m": theta_m,
                    pre + "vd": avg["vd"],
                    pre + "vq": avg["vq"],
                    pre + "va": avg["va"],
                    pre + "vb": avg["vb"],
                    pre + "vc": avg["vc"],
                    pre + "theta_e": (m.pole_pairs * theta_m) % (2.0 * math.pi),
                    pre + "omega_m": self.motor_speed(motor),
                    pre + "torque": self.electromagnetic_torque(motor),
                    pre + "torque_avg": avg["torque"],
                    pre + "gear_torque": gear,
                    pre + "gear_torque_avg": avg["gear_torque"],
                    pre + "ext_torque": float(self._ext[i]),
                    pre + "load_torque": gear + float(self._ext[i]),
                    pre + "fault": 1.0 if self._forced_open[i] else 0.0,
                    pre + "oc_trip": 1.0 if self._trip[i, 1] else 0.0,
                }
            )
            sample = self._last_sample[i]
            for key in ("ia", "ib", "ic"):
                values[pre + key + "_meas"] = getattr(sample, key) if sample is not None else 0.0
        return values

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _motor_index(motor: int) -> int:
        if motor.__class__ is int and 0 < motor < 3:  # the common case first (about ten calls per io period)
            return motor - 1
        if motor not in (1, 2) or isinstance(motor, bool):
            raise ValueError(f"motor must be 1 or 2, got {motor!r}")
        return motor - 1

    def _checked_duties(
        self, duties1: Sequence[float], duties2: Sequence[float]
    ) -> tuple[float, float, float, float, float, float]:
        """Both inverters' three duties as Python floats in [0, 1], or the precise ValueError
        (`_diagnose_duties`). Both in one call: this runs every io period."""
        try:
            d1a, d1b, d1c = duties1
            d2a, d2b, d2c = duties2
            fast = (
                type(d1a) is float
                and type(d1b) is float
                and type(d1c) is float
                and type(d2a) is float
                and type(d2b) is float
                and type(d2c) is float
                and 0.0 <= d1a <= 1.0
                and 0.0 <= d1b <= 1.0
                and 0.0 <= d1c <= 1.0
                and 0.0 <= d2a <= 1.0
                and 0.0 <= d2b <= 1.0
                and 0.0 <= d2c <= 1.0
            )
        except (TypeError, ValueError):
            fast = False
        if not fast:
            self._diagnose_duties("duties1", duties1)
            self._diagnose_duties("duties2", duties2)
            d1a, d1b, d1c = (float(d) for d in duties1)
            d2a, d2b, d2c = (float(d) for d in duties2)
        return d1a, d1b, d1c, d2a, d2b, d2c

    @staticmethod
    def _diagnose_duties(name: str, duties: Sequence[float]) -> None:
        """Raise the precise error for bad duties (slow path; plain floats in range never get here)."""
        try:
            count = len(duties)
        except TypeError:
            raise ValueError(f"{name} must be a sequence of three duty cycles, got {duties!r}") from None
        if count != 3:
            raise ValueError(f"{name} must hold three duty cycles (phase a, b, c), got {count}")
        for leg in range(3):
            value = duties[leg]
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise ValueError(f"{name}[{leg}] must be a number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"{name}[{leg}] is not finite ({value!r})")
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name}[{leg}] = {value!r} is outside the duty range [0, 1]")

    def _discretisation(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        key = round(h, 15)
        pair = self._discrete.get(key)
        if pair is None:
            if self._switching and h * self.params.inverter.pwm_hz > _MAX_PWM_PERIODS_PER_SUBSTEP:
                raise ValueError(
                    f"switch-level substeps may span at most {_MAX_PWM_PERIODS_PER_SUBSTEP} PWM "
                    f"periods; {h} s at {self.params.inverter.pwm_hz} Hz is too long"
                )
            pair = mechanics.discretise(self._A, self._B, h)
            if len(self._discrete) > 8:
                self._discrete.clear()
            self._discrete[key] = pair
        return pair
