"""The plant node: the physics, the driver and load environment, the bench clock's logic, the trace.

`publish(k)` (called by the clock host at tick k):
  1. consumes the node frames of tick k-1: both duty frames (E2E-checked: a frame that fails never reaches
     the inverter), both ECU statuses and the supervisor command (for the trace only: iq_ref, ecu_fault,
     mode) and any gate-fault arming frames;
  2. completes and writes trace row k-1;
  3. returns the frames of tick k: PLANT_Tick is sent by the host; here the two sensor frames, the vehicle
     frame and the steering request, all sampled from the state at t_k.
`advance(k)` integrates [t_k, t_k+1) with the duties of tick k-1 (one-sample computation delay).

Two rates (docs/design.md): with `io_per_tick` N > 1 the duty frames are tagged with the io period index
j = k N + s. `publish(k)` then takes the CAN-cycle inputs only and sends the sense frames of j = k N with
the CAN frames; `io_sample(j)` (s >= 1) sends the sense frames of j, and `io_advance(j)` takes the duty
frames of j-1 and integrates [t_j, t_j+1); trace row k averages over the N io periods of tick k.

A gate-driver watchdog (like a real inverter's) switches an inverter's gates off when no fresh duty frame
has arrived for `WATCHDOG_TICKS` ticks, so a dead ECU's motor becomes a diode rectifier instead of
running on a stale duty forever.

Protection lives where it does in a real drive: each inverter's gate driver has a hardware overcurrent
trip (`InverterParams.overcurrent_trip_a` for `overcurrent_trip_s`, checked inside the plant's
integration), which latches all six gates off; the driver's fault line reaches the ECU as
`PLANT_Mx_Sense.DriverFault` (emulated wiring), and the ECU reports `overcurrent` in its status.

Divergence (a non-finite plant state, or one beyond `PlantParams.bounds`) ends the run: `end_reason`
names the tick and the quantity, the trace ends at the last good row, and the hosts stop the bench.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import Any

from emulator.nodes.base import NodeLogic, Outgoing, _tuple_new
from emulator.nodes.signals import tick_field
from emulator.nodes.trace import MovingRms, TraceWriter
from emulator.physics.plant import PlantDiverged
from emulator.protocol import Protocol, unwrap_tick
from emulator.scenario import Scenario

WATCHDOG_TICKS = 3
#: the values of PLANT_Mx_Sense the plant sends, in the DBC's order (checked when the plant is built)
SENSE_FIELDS = ("Tick", "Ia", "Ib", "Ic", "ThetaE", "OmegaM", "ThetaM", "Vdc", "DriverFault")
#: the values of ECUx_Duty after its E2E CRC and counter, in the DBC's order (checked when the plant is built)
DUTY_RECORD_FIELDS = ("GateEnable", "Tick", "DutyA", "DutyB", "DutyC")


class PlantLogic(NodeLogic):
    name = "plant"
    inputs = {
        "ECU1_Duty": -1,
        "ECU2_Duty": -1,
        "ECU1_Status": -1,
        "ECU2_Status": -1,
        "SUP_MotorCmd": -1,
        "FI_GateFault": None,
    }
    trigger = None

    def __init__(
        self,
        proto: Protocol,
        scenario: Scenario,
        plant,
        steering: Callable,
        load: Callable,
        trace_path: str | Path | None,
        rms_window_ticks: int,
        on_gate_fault: Callable[[int, float], None] | None = None,
    ) -> None:
        self.io_per_tick = scenario.io_per_tick
        if self.io_per_tick > 1:
            self.io_inputs = frozenset({"ECU1_Duty", "ECU2_Duty"})
        super().__init__(proto)
        self.io_s = scenario.io_s
        #: io periods without a fresh duty frame before the gate watchdog trips (WATCHDOG_TICKS CAN ticks)
        self.watchdog_periods = WATCHDOG_TICKS * self.io_per_tick
        #: sums over the io periods of the tick of the plant's step averages (two-rate bench)
        self._row_sums = plant.new_step_average_sums()
        self._average_columns = plant.step_average_columns()
        self.plant = plant
        self.steering = steering
        self.load = load
        #: told (motor, t_s) when a gate fault takes effect (the paper's load semantics move the loads then)
        self.on_gate_fault = on_gate_fault
        self.tick_s = scenario.tick_s
        self.n_ticks = scenario.n_ticks
        self.ratio = scenario.steering.ratio
        self.vdc = scenario.plant.inverter.vdc
        #: duty frames decode into their records (named tuples), sense frames encode from tuples in
        #: SENSE_FIELDS order: the io-rate path, no dict per frame
        self.duty_rx = {
            m: proto.receiver(f"ECU{m}_Duty", WATCHDOG_TICKS * self.tick_s, record=True) for m in (1, 2)
        }
        self.status_rx = {m: proto.receiver(f"ECU{m}_Status", WATCHDOG_TICKS * self.tick_s) for m in (1, 2)}
        self.cmd_rx = proto.receiver("SUP_MotorCmd", WATCHDOG_TICKS * self.tick_s)
        self.duties = {1: (0.5, 0.5, 0.5), 2: (0.5, 0.5, 0.5)}
        self.gate_enable = {1: False, 2: False}
        self.duty_age = {1: 1 << 30, 2: 1 << 30}
        self.duty_tick: dict[int, int | None] = {1: None, 2: None}  # bench tick of the duty frame in use
        #: per tick k: k - tick of the older of the two duty frames in use (1 = the design's one-sample delay)
        self.command_age_ticks: list[int | None] = []  # per tick k (single-rate), None before both duties
        self.iq_ref = {1: 0.0, 2: 0.0}
        self.ecu_fault = {1: 0, 2: 0}
        self.mode = 0
        self.gate_arms: list[tuple[int, int, int]] = []
        self.applied_gate_faults: list[dict] = []
        self.rms = {1: MovingRms(rms_window_ticks), 2: MovingRms(rms_window_ticks)}
        self._prefix = {1: "m1_", 2: "m2_"}
        self.pending_row: dict | None = None
        self.ticks_done = 0
        self.watchdog_trips = {1: 0, 2: 0}
        self.overcurrent_trips: list[dict] = []
        #: why the run ended before its last tick (one line: what, at which tick), or None
        self.end_reason: str | None = None
        extra = (
            [c for c in plant.trace_values() if not c.startswith(("m1_", "m2_"))]
            + [c for c in plant.trace_values() if c.startswith(("m1_", "m2_"))]
            + ["steer_rate"]
        )
        self.trace = TraceWriter(trace_path, extra)
        self._sense_names = {m: f"PLANT_M{m}_Sense" for m in (1, 2)}
        self._duty_names = {m: f"ECU{m}_Duty" for m in (1, 2)}
        for name in self._duty_names.values():
            fields = tuple(proto.record_codec(name).record_type._fields)
            if fields != (f"{name}_CRC", f"{name}_Counter", *DUTY_RECORD_FIELDS):
                raise ValueError(f"{name}: expected the signals {DUTY_RECORD_FIELDS} after its E2E header")
        from emulator.nodes import plant_kernel  # here: it imports the kernels (numba)
        from emulator.protocol.frame_kernel import FrameBuffers

        #: the sense frames, built with their samples by the kernels (`_sense_frames`): per motor its
        #: number, message name, frame ID, FD flag and `FrameBuffers`
        self._sense_kernel = plant_kernel.sense_frame
        self._sense_frame_kernels = tuple(
            (
                m,
                self._sense_names[m],
                proto.frame_id(self._sense_names[m]),
                proto.is_fd(self._sense_names[m]),
                FrameBuffers(proto, self._sense_names[m], SENSE_FIELDS),
            )
            for m in (1, 2)
        )
        bits = {proto.spec(name).tick_bits for name in self._sense_names.values()}
        if len(bits) != 1 or not 0 < next(iter(bits)) < 32:
            raise ValueError(f"PLANT_Mx_Sense: expected one narrow Tick width, the DBC says {sorted(bits)}")
        #: the duty frames' `consume` per io period (`_duty_io_consumer`)
        self._consume_duty_io = {m: self._duty_io_consumer(m) for m in (1, 2)}
        #: `tick_field` of a sense frame's Tick as a mask (it runs twice per io period)
        self._sense_tick_mask = (1 << bits.pop()) - 1
        self._trip_limit_a = plant.params.inverter.overcurrent_trip_a

    # ------------------------------------------------------------------ inputs of tick k-1
    def _duty_io_consumer(self, m: int) -> Callable[[int, bool], Any]:
        """`NodeLogic.io_consumer` of motor m's duty frames, whose common case (one due frame, CRC good, in
        sequence, in range) is decoded and sequence-checked in one compiled call
        (`emulator.nodes.plant_kernel.duty_values`) and closes the receive cycle as the receiver would
        (`Receiver.receive_in_sequence_cycle`); any other frame, or none, takes the io consumer's path.
        Measured with `scripts/bench_io_period.py --scenario scenarios/demo.toml --controller sade-stsmc
        --duration-s 0.5` (CPU clock, three pairs back to back with the Python path): the duty frame reads
        6.4 -> 5.2 us per io period (both motors), the plant's io advance 15.3 -> 13.6 us."""
        from emulator.nodes import plant_kernel  # here: it imports the kernels (numba)
        from emulator.protocol.frame_kernel import FrameBuffers, is_compiled

        name, receiver, period_s = self._duty_names[m], self.duty_rx[m], self.io_s
        take_io = self.io_taker(name)
        cycle_io = self.io_cycler(receiver, period_s)
        consume = self.consume
        checker = receiver.checker
        if checker is None:
            raise ValueError(f"{name}: expected an E2E-protected message")
        record_type = self.proto.record_codec(name).record_type
        frame = FrameBuffers(self.proto, name, tuple(record_type._fields), e2e_header=True)
        decode = functools.partial(plant_kernel.duty_values, frame.layout)
        if is_compiled():  # its one signature loaded from numba's cache now, not in the first io period
            plant_kernel.duty_values(frame.layout.copy(), bytes(len(frame.out)), 0)

        def consume_duty_io(j: int, realtime: bool) -> Any:
            pending = take_io(j, realtime)
            if pending is None:
                return consume(name, receiver, j, realtime, period_s)
            last = checker.last_counter
            if pending[2] is True and last is not None:  # [2]: Pending.crc_ok
                result = decode(pending[1], last)
                if result[0]:
                    values = _tuple_new(record_type, result[1:])
                    receiver.receive_in_sequence_cycle(values, result[2], j * period_s)
                    return values
            return cycle_io(pending, j)

        return consume_duty_io

    def _consume_duty(self, m: int, tag: int, realtime: bool, io_period: bool = False) -> None:
        """The duty frame of motor m due at `tag` (a CAN tick, or with `io_period` an io period on the
        two-rate bench)."""
        if io_period:
            fresh = self._consume_duty_io[m](tag, realtime)
        else:
            fresh = self.consume(self._duty_names[m], self.duty_rx[m], tag, realtime)
        if fresh is not None:
            # the record in DBC order (checked in __init__): scaled duties decode as floats, GateEnable and
            # Tick as ints (one unpack instead of seven attribute reads and conversions, per io period)
            _, _, gate, tick, duty_a, duty_b, duty_c = fresh
            self.duties[m] = (duty_a, duty_b, duty_c)
            self.gate_enable[m] = gate != 0
            self.duty_age[m] = 0
            if self.io_per_tick == 1:  # the single-rate bench's command age (`_consume`)
                self.duty_tick[m] = unwrap_tick(tick, tag, 16)
        else:
            self.duty_age[m] += 1
            if self.duty_age[m] == self.watchdog_periods:
                self.watchdog_trips[m] += 1

    def _consume(self, k: int, realtime: bool) -> None:
        two_rate = self.io_per_tick > 1
        for m in (1, 2):
            if not two_rate:
                self._consume_duty(m, k, realtime)
            status = self.consume(f"ECU{m}_Status", self.status_rx[m], k, realtime)
            if status is not None:
                self.iq_ref[m] = float(status["IqRef"])
                self.ecu_fault[m] = int(int(status["FaultCode"]) != 0)
        if not two_rate and k < self.n_ticks:  # one entry per tick (None: a motor has had no duty frame yet),
            # so that entry k is tick k's (tick_lateness_us.csv writes them beside the ticks' lateness)
            first, second = self.duty_tick[1], self.duty_tick[2]
            self.command_age_ticks.append(None if first is None or second is None else k - min(first, second))
        cmd = self.consume("SUP_MotorCmd", self.cmd_rx, k, realtime)
        if cmd is not None:
            self.mode = int(cmd["Mode"])
        for arm in self.events("FI_GateFault", k, realtime):
            item = (int(arm["Tick"]), int(arm["Motor"]), int(arm["OpenMask"]))
            if item not in self.gate_arms and item[1] in (1, 2):
                self.gate_arms.append(item)

    def _finish_row(self) -> None:
        row = self.pending_row
        if row is None:
            return
        row["mode"] = self.mode
        for m in (1, 2):
            row[f"m{m}_iq_ref"] = self.iq_ref[m]
            row[f"m{m}_ecu_fault"] = self.ecu_fault[m]
        self.trace.write(row)
        self.pending_row = None

    # ------------------------------------------------------------------ the tick
    def publish(self, k: int, realtime: bool = False) -> list[Outgoing]:
        self._consume(k, realtime)
        self._finish_row()
        if k >= self.n_ticks:
            self.trace.close()
            return []
        p = self.plant
        t = k * self.tick_s
        steer, steer_rate = self.steering(t, p)
        out = self._sense_frames(k * self.io_per_tick)  # the motors' samples, before the vehicle's
        vehicle = p.vehicle_sense()
        row = p.trace_values()
        row["t"] = t
        row["tick"] = k
        row["steer_ref"] = steer
        row["steer_rate"] = steer_rate
        row["motor_angle_ref"] = self.ratio * steer
        for m in (1, 2):
            row[f"m{m}_irms"] = self.rms[m].update(row[f"m{m}_ia"], row[f"m{m}_ib"], row[f"m{m}_ic"])
        self.pending_row = row
        out.append(
            self.encode(
                "PLANT_Vehicle",
                {
                    "Tick": tick_field(self.proto, "PLANT_Vehicle", k),
                    "RackPos": vehicle.rack_x,
                    "DeltaF": vehicle.delta_f,
                    "VehicleSpeed": vehicle.speed_mps,
                },
                saturate=True,
            )
        )
        out.append(
            self.encode(
                "PLANT_SteerReq",
                {
                    "Tick": tick_field(self.proto, "PLANT_SteerReq", k),
                    "SteerAngle": steer,
                    "SteerRate": steer_rate,
                },
                saturate=True,
            )
        )
        return out

    def _sense_frames(self, tag: int) -> list[Outgoing]:
        """Both motors' samples at the present state and their sense frames tagged `tag`, each in one
        compiled call (`emulator.nodes.plant_kernel.sense_frame`, through `Plant.sense_with`)."""
        sense_with = self.plant.sense_with
        kernel = self._sense_kernel
        tick = float(tag & self._sense_tick_mask)
        vdc = float(self.vdc)
        out = []
        for m, name, frame_id, is_fd, frame in self._sense_frame_kernels:
            if not sense_with(m, kernel, frame.layout, frame.out, tick, vdc):
                # a value outside its raw range: the record codec names it (raises)
                self.proto.record_codec(name).encode_saturating(*frame.values())
                raise AssertionError(
                    "the record codec encoded what the frame kernel could not"
                )  # pragma: no cover
            out.append(_tuple_new(Outgoing, (name, frame_id, bytes(frame.out), is_fd)))
        return out

    def io_sample(self, j: int) -> list[Outgoing]:
        """Two-rate bench, io period j = k N + s with s >= 1: both motors' sense frames sampled at t_j
        (those of s = 0 go out with the CAN frames of `publish(k)`)."""
        return self._sense_frames(j)

    def io_advance(self, j: int, realtime: bool = False) -> None:
        """Two-rate bench: take the duty frames of io period j-1, integrate [t_j, t_j+1); at the last io
        period of tick k, complete the tick's averages in trace row k."""
        if self.end_reason is not None:
            return
        k, sub = divmod(j, self.io_per_tick)
        self._consume_duty(1, j, realtime, True)
        self._consume_duty(2, j, realtime, True)
        sums = self._row_sums
        if sub == 0:
            self._apply_gate_arms(k)
            sums.fill(0.0)
        limit = self.watchdog_periods
        t1, t2 = self.load(j * self.io_s)
        try:
            trips = self.plant.step(
                self.duties[1],
                self.gate_enable[1] and self.duty_age[1] < limit,
                self.duties[2],
                self.gate_enable[2] and self.duty_age[2] < limit,
                t1,
                t2,
                self.io_s,
                sums,
            )
        except PlantDiverged as exc:
            self._note_trips(k)
            self.end_reason = f"plant diverged at tick {k} (io period {j}): {exc}"
            self.pending_row = None
            self.trace.close()
            return
        if trips:  # a gate driver latched or saw a current above its threshold (bits of Plant.step)
            self._note_trips(k)
        if sub == self.io_per_tick - 1:
            row = self.pending_row
            n = float(self.io_per_tick)
            col = self._average_columns
            for m in (1, 2):
                pre = self._prefix[m]
                motor_sums = sums[m - 1].tolist()  # Python floats: the trace formats floats
                for key in ("vd", "vq", "va", "vb", "vc"):
                    row[pre + key] = motor_sums[col[key]] / n
                row[pre + "torque_avg"] = motor_sums[col["torque"]] / n
                row[pre + "gear_torque_avg"] = motor_sums[col["gear_torque"]] / n
            self.ticks_done = k + 1

    def _apply_gate_arms(self, k: int) -> None:
        for arm in list(self.gate_arms):
            tick, motor, mask = arm
            if tick <= k:
                self.plant.set_gate_open(motor, mask)
                self.gate_arms.remove(arm)
                self.applied_gate_faults.append({"tick": k, "motor": motor, "open_mask": mask})
                if self.on_gate_fault is not None:
                    self.on_gate_fault(motor, k * self.tick_s)

    def advance(self, k: int) -> None:
        p = self.plant
        self._apply_gate_arms(k)
        enable = {m: self.gate_enable[m] and self.duty_age[m] < WATCHDOG_TICKS for m in (1, 2)}
        t1, t2 = self.load(k * self.tick_s)
        try:
            p.step(self.duties[1], enable[1], self.duties[2], enable[2], t1, t2, self.tick_s)
        except PlantDiverged as exc:
            self._note_trips(k)  # a gate driver that tripped inside the diverging step did so before it
            self.end_reason = f"plant diverged at tick {k}: {exc}"
            self.pending_row = None  # row k would hold the averages of a step that never happened
            self.trace.close()
            return
        self._note_trips(k)
        row = self.pending_row
        for m in (1, 2):  # the tick's averages: applied terminal voltages, torques
            avg = p.last_step_averages(m)
            pre = self._prefix[m]
            for key in ("vd", "vq", "va", "vb", "vc"):
                row[pre + key] = avg[key]
            row[pre + "torque_avg"] = avg["torque"]
            row[pre + "gear_torque_avg"] = avg["gear_torque"]
        self.ticks_done = k + 1

    def _note_trips(self, k: int) -> None:
        if len(self.overcurrent_trips) == 2:  # both noted already (this runs once per io period)
            return
        trip_times, peaks = self.plant.trip_summary()
        for m in (1, 2):
            tripped = trip_times[m - 1] is not None or peaks[m - 1] > self._trip_limit_a
            if tripped and not any(t["motor"] == m for t in self.overcurrent_trips):
                self.overcurrent_trips.append({"motor": m, "tick": k, "peak_phase_current_a": peaks[m - 1]})

    def step(self, k: int, realtime: bool = False) -> list[Outgoing]:
        """A whole tick: publish(k), then advance(k) (the clock host interleaves sending between them)."""
        out = self.publish(k, realtime)
        if k < self.n_ticks:
            self.advance(k)
        return out

    def start_trace_writer(self) -> None:
        """Start the trace's writer process before the tick loop (realtime: `TraceWriter.start_writer`)."""
        self.trace.start_writer()

    def close(self) -> None:
        """Write the trace out (the host calls this at the end of the run, also an early end)."""
        self.trace.close()

    def stats(self) -> dict:
        out = super().stats()
        out["e2e"] = {f"ECU{m}_Duty": self.duty_rx[m].counts.as_dict() for m in (1, 2)}
        out["watchdog_trips"] = dict(self.watchdog_trips)
        out["gate_faults_applied"] = list(self.applied_gate_faults)
        out["overcurrent_trips"] = list(self.overcurrent_trips)
        out["peak_phase_current_a"] = {m: self.plant.peak_phase_current(m) for m in (1, 2)}
        out["end_reason"] = self.end_reason
        out["trace_rows"] = self.trace.rows
        ages = [a for a in self.command_age_ticks if a is not None]
        out["command_age_ticks"] = (
            {
                "min": min(ages),
                "mean": sum(ages) / len(ages),
                "max": max(ages),
                "over_1": sum(1 for a in ages if a > 1),
            }
            if ages
            else None
        )
        return out
