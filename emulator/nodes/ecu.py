"""A motor ECU: FOC current control, mean-deviation coupling, open-switch diagnosis, handover.

Per tick k (docs/design.md): the sensor frame of tick k, the supervisor command and the peer's status of
tick k-1, each E2E-checked (a frame that fails the check never reaches a control law). Out: the duty
frame and the status frame of tick k.

Behaviour on loss (stated once, here):
- supervisor command: the last valid command is held for `command_timeout_ticks`; after that the ECU
  goes to all-gates-off (State gates-off, FaultCode supervisor-lost) until valid commands return;
- peer status: the last valid peer current is held for `peer_timeout_ticks`; after that the coupling is
  disabled (its output decays) and State says degraded;
- sensor frame: the last sample is held (counted); the current loop runs on it.
Overcurrent: the gate driver's fault line (`PLANT_Mx_Sense.DriverFault`, its hardware trip latched the
gates off) makes the ECU report FaultCode `overcurrent` and keep its own gates off; the supervisor treats
it as any motor fault (hands the load to the other motor, or safe stop when both are faulty).
Two rates (docs/design.md): with `io_per_tick` N > 1 the host calls `io_step(j)` once per io period j
instead of `step(k)`: the sense frame tagged j, FOC, the current law and the detector on every io sample,
one duty frame tagged j; at the first io sample of tick k (j = k N) first the CAN-cycle part (command and
peer status of tick k-1, mode logic, coupling, the status frame of tick k), whose current reference is
held over the tick.

Handover: in single-ECUx mode the other ECU follows its (decaying) demand and, once the load transfer
has reached its last step with zero demand, switches its gates off. Safe stop: gates off.
"""

from __future__ import annotations

from enum import IntEnum

from controllers.foc import clarke, park
from controllers.steering import Mode
from emulator.nodes.base import NodeLogic, Outgoing, _tuple_new
from emulator.nodes.schedule_guard import ScheduleGuard
from emulator.nodes.signals import tick_field
from emulator.protocol import Protocol
from emulator.protocol.bench import other_motor
from emulator.scenario import Scenario

CONTROLLER_CODES = {"pi": 0, "stsmc": 1, "hinf": 2, "sade-stsmc": 3}


class EcuState(IntEnum):
    """ECUx_Status.State (the DBC value table of that signal)."""

    INIT = 0
    READY = 1
    RUN = 2
    DEGRADED = 3
    HANDOVER = 4
    GATES_OFF = 5
    FAULT = 6


COUPLING_CODES = {"none": 0, "pid": 1, "fuzzy-pid": 2}
#: the values of ECUx_Duty the ECU sends, in the DBC's order (checked when the ECU is built)
DUTY_FIELDS = ("GateEnable", "Tick", "DutyA", "DutyB", "DutyC")
#: ECUx_Status.FaultCode values this module sets itself (the DBC value table names them)
FAULT_OVERCURRENT = 11
FAULT_SUPERVISOR_LOST = 13


class EcuLogic(NodeLogic):
    def __init__(self, proto: Protocol, scenario: Scenario, index: int, foc, coupling, detector) -> None:
        self.index = index
        self.peer = other_motor(index)
        self.name = f"ecu{index}"
        self.sense_name = f"PLANT_M{index}_Sense"
        self.duty_name = f"ECU{index}_Duty"
        duty_bits = proto.spec(self.duty_name).tick_bits or 32
        #: the duty frame's Tick as a mask (`tick_field`, once per io period); 0: a full-width field
        self._duty_tick_mask = (1 << duty_bits) - 1 if duty_bits < 32 else 0
        self.peer_name = f"ECU{self.peer}_Status"
        self.inputs = {self.sense_name: 0, "SUP_MotorCmd": -1, self.peer_name: -1}
        self.trigger = self.sense_name
        self.io_per_tick = scenario.io_per_tick
        if self.io_per_tick > 1:
            self.io_inputs = frozenset({self.sense_name})
            self.trigger = None  # the host steps a two-rate ECU per io period, not on a CAN trigger
        super().__init__(proto)
        self.tick_s = scenario.tick_s
        self.io_s = scenario.io_s
        self.command_timeout = scenario.ecu.command_timeout_ticks
        self.peer_timeout = scenario.ecu.peer_timeout_ticks
        self.transfer_steps = scenario.supervisor.transfer_steps
        self.pole_pairs = scenario.plant.motor(index).pole_pairs
        self.controller_code = CONTROLLER_CODES[scenario.controller]
        self.coupling_code = COUPLING_CODES[scenario.coupling]
        self.foc = foc
        self.coupling = coupling
        self.detector = detector
        from emulator.nodes import ecu_kernel  # here: it imports the kernels (numba)
        from emulator.protocol.frame_kernel import FrameBuffers

        #: the duty frame built by the kernels (every duty frame this ECU sends): FOC, current law, detector
        #: and the duty frame of one sample in one compiled call (`_current_loop`, `io_step`; the FOC and
        #: detector objects own its arrays)
        self._duty_kernel = FrameBuffers(proto, self.duty_name, DUTY_FIELDS)
        self._pack_duty = ecu_kernel.pack_duty
        #: the sense frame's layout: decoded in the compiled call too where the io period allows (`io_step`)
        sense = FrameBuffers(proto, self.sense_name, proto.record_codec(self.sense_name).fields)
        self._io_exchange, self._io_frame_exchange = ecu_kernel.io_exchange_functions(
            foc, detector, self._duty_kernel, sense
        )
        self._pole_pairs_f = float(self.pole_pairs)
        self._duty_sender, self._duty_id, self._duty_fd = self._sender_entry(self.duty_name)
        self.cmd_rx = proto.receiver("SUP_MotorCmd", self.command_timeout * self.tick_s)
        self.peer_rx = proto.receiver(self.peer_name, self.peer_timeout * self.tick_s)
        #: the sense frame decodes into its record (a named tuple: `sample.Ia`), the duty frame encodes from
        #: a tuple in DUTY_FIELDS order: the io-rate path, no dict per frame
        self.sense_rx = proto.receiver(self.sense_name, self.command_timeout * self.tick_s, record=True)
        self._consume_sense_io = self.io_consumer(self.sense_name, self.sense_rx, self.io_s)
        #: the parts of that consume (`io_step`'s compiled path takes the frame and hands it back to the
        #: receiver's general path only when a value is out of range)
        self._take_sense_io = self.io_taker(self.sense_name)
        self._cycle_sense_io = self.io_cycler(self.sense_rx, self.io_s)
        self._sense_record = proto.record_codec(self.sense_name).record_type
        self.sample = None
        self.sample_fresh = False
        self.cmd = None
        self.cmd_age = 1 << 30
        self.peer_iq = 0.0
        self.peer_age = 1 << 30
        self.state = EcuState.INIT
        self.fault_code = 0
        self.fault_tick: int | None = None
        self.sensor_holds = 0
        #: realtime: whether this sample came on the bench's schedule (else the detector skips it)
        self.schedule = ScheduleGuard(self.io_s if self.io_per_tick > 1 else self.tick_s)
        self.sample_on_schedule = True
        #: two-rate bench: (gates on, q-current reference in A) decided on the CAN tick, held over it
        self.held_reference = (False, 0.0)

    # ------------------------------------------------------------------ inputs
    def _read_sensor(self, k: int, realtime: bool, io_period: bool = False) -> None:
        """The sense frame of tick k, or (`io_period`) of io period k on the two-rate bench."""
        if io_period:
            sample = self._consume_sense_io(k, realtime)
        else:
            sample = self.consume(self.sense_name, self.sense_rx, k, realtime)
        self._note_sample(sample)

    def _note_sample(self, sample) -> None:
        """The sense frame's usable values this period (None: the last sample is held, counted)."""
        self.sample_fresh = sample is not None
        if sample is not None:
            self.sample = sample
        else:
            self.sensor_holds += 1

    # ------------------------------------------------------------------ the tick
    def _read_network(self, k: int, realtime: bool) -> None:
        """The CAN-cycle inputs of tick k: the supervisor command and the peer status of tick k-1."""
        cmd = self.consume("SUP_MotorCmd", self.cmd_rx, k, realtime)
        if cmd is not None:
            self.cmd, self.cmd_age = cmd, 0
        else:
            self.cmd_age += 1
        peer = self.consume(self.peer_name, self.peer_rx, k, realtime)
        if peer is not None:
            self.peer_iq, self.peer_age = float(peer["IqMeas"]), 0
        else:
            self.peer_age += 1

    def step(self, k: int, realtime: bool = False) -> list[Outgoing]:
        """Single-rate tick k: one current sample, one duty frame, one status frame."""
        self._read_sensor(k, realtime)
        self._read_network(k, realtime)
        self.sample_on_schedule = self.schedule.trusted(k) if realtime else True
        if self.sample is None:  # nothing measured yet: stay off
            return [self._duty_frame(k, False, 0.5, 0.5, 0.5), self._status_frame(k, 0.0, 0.0, 0.0)]

        s = self.sample
        ia, ib, ic = float(s.Ia), float(s.Ib), float(s.Ic)
        theta_e = float(s.ThetaE)
        omega_e = float(s.OmegaM) * self.pole_pairs

        if int(s.DriverFault) and self.fault_code != FAULT_OVERCURRENT:
            self.fault_code, self.fault_tick = FAULT_OVERCURRENT, k
        gates_on, iq_demand, coupling_on = self._decide()
        id_meas, iq_meas = park(*clarke(ia, ib, ic), theta_e)
        comp = self.coupling.step(iq_meas, self.peer_iq, coupling_on)
        iq_ref = iq_demand + comp if gates_on else 0.0
        duty = self._current_loop(k, ia, ib, ic, theta_e, omega_e, float(s.Vdc), iq_ref, gates_on)
        return [duty, self._status_frame(k, iq_meas, id_meas, iq_ref)]

    def _current_loop(
        self,
        k: int,
        ia: float,
        ib: float,
        ic: float,
        theta_e: float,
        omega_e: float,
        vdc: float,
        iq_ref: float,
        gates_on: bool,
    ) -> Outgoing:
        """FOC + the current law on this sample (gates off: the law reset, mid duties), then the detector on
        it, and the duty frame of tick k: one compiled call (emulator.nodes.ecu_kernel.ecu_io_exchange)."""
        code, packed = self._io_exchange(
            ia,
            ib,
            ic,
            theta_e,
            omega_e,
            iq_ref,
            vdc,
            gates_on,
            self.sample_fresh and self.sample_on_schedule,
            float(self._duty_tag(k)),
            self._duty_sender.counter,
        )
        if code:
            self._diagnose(k, code)
        return self._sent_duty(packed)

    def _diagnose(self, k: int, code: int) -> None:
        """The open-switch detector's code of this sample (nonzero): the first report latches the tick; a
        refinement (switch -> phase or several) updates the code; a latched driver trip (overcurrent)
        outranks what the detector reads from the dead currents."""
        if code < 0:
            raise ValueError("detector inputs must be finite")
        if code != self.fault_code and self.fault_code != FAULT_OVERCURRENT:
            self.fault_code = code
            if self.fault_tick is None:
                self.fault_tick = k

    def io_step(self, j: int, realtime: bool = False) -> list[Outgoing]:
        """Two-rate io period j (tick k = j // N): the current loop on sample j; at j = k N first the
        CAN-cycle part of tick k. Returns the duty frame of j (and, at j = k N, the status of tick k).

        Per io period (20,000 a second per ECU at the default rate) this is the sense read and one compiled
        call (FOC, current law, SVPWM, detector and the duty frame's payload with its P01 counter and CRC:
        emulator.nodes.ecu_kernel.ecu_io_exchange); no tuple or list is built that the frame does not
        need."""
        self.sample_on_schedule = on_schedule = self.schedule.trusted(j) if realtime else True
        if j % self.io_per_tick and on_schedule:  # not a CAN-cycle period: the compiled path may take it
            pending = self._take_sense_io(j, realtime)
            if pending is None:
                self._read_sensor(j, realtime, True)  # none due, or several pending: the general path
            else:
                duty = self._frame_io_period(j, pending)
                if duty is not None:
                    return [duty]
                self._note_sample(self._cycle_sense_io(pending, j))  # a value out of range: counted there
        else:
            self._read_sensor(j, realtime, True)
        s = self.sample
        if s is None:  # nothing measured yet: stay off (the CAN-cycle part still runs and reports)
            duty = self._duty_frame(j, False, 0.5, 0.5, 0.5)
            if j % self.io_per_tick:
                return [duty]
            k = j // self.io_per_tick
            self._read_network(k, realtime)
            self.held_reference = (False, 0.0)
            return [duty, self._status_frame(k, 0.0, 0.0, 0.0)]
        # the gate driver's fault line, read with every sample (as `step` does once per tick)
        if s.DriverFault and self.fault_code != FAULT_OVERCURRENT:
            self.fault_code, self.fault_tick = FAULT_OVERCURRENT, j // self.io_per_tick
        status = None
        if j % self.io_per_tick == 0:
            status = self._can_cycle(j // self.io_per_tick, s, realtime)
        gates_on, iq_ref = self.held_reference
        # `_current_loop` and `_duty_frame` in one compiled call (emulator.nodes.ecu_kernel). Scaled
        # signals: the record's values are Python floats already, but Vdc (factor 1) decodes to an int:
        # float() keeps the compiled call to its one signature (see io_exchange_function)
        sender = self._duty_sender
        code, packed = self._io_exchange(
            s.Ia,
            s.Ib,
            s.Ic,
            s.ThetaE,
            s.OmegaM * self.pole_pairs,
            iq_ref,
            float(s.Vdc),
            gates_on,
            self.sample_fresh and on_schedule,
            float(j & self._duty_tick_mask if self._duty_tick_mask else self._duty_tag(j)),
            sender.counter,
        )
        if code:
            self._diagnose(j // self.io_per_tick, code)
        duty = self._sent_duty(packed)
        return [duty] if status is None else [duty, status]

    def _frame_io_period(self, j: int, pending) -> Outgoing | None:
        """Io period j (not a CAN-cycle one) on its sense frame `pending`, taken off the queue: decoded,
        range-checked, the io sample and the duty frame in one compiled call
        (emulator.nodes.ecu_kernel.ecu_io_frame_exchange), the receiver's cycle closed as for a frame it
        decoded itself (`Receiver.receive_decoded_cycle`). Returns the duty frame, or None when a value
        is out of range (nothing ran then: the caller hands the frame to the receiver's general path)."""
        gates_on, iq_ref = self.held_reference
        result = self._io_frame_exchange(
            pending[1],
            self._pole_pairs_f,
            iq_ref,
            gates_on,
            float(j & self._duty_tick_mask if self._duty_tick_mask else self._duty_tag(j)),
            self._duty_sender.counter,
        )
        if not result[0]:
            return None
        sample = self.sample = _tuple_new(self._sense_record, result[3:])
        self.sample_fresh = True
        self.sense_rx.receive_decoded_cycle(sample, j * self.io_s)
        # the gate driver's fault line, as in `io_step`
        if sample.DriverFault and self.fault_code != FAULT_OVERCURRENT:
            self.fault_code, self.fault_tick = FAULT_OVERCURRENT, j // self.io_per_tick
        if result[1]:
            self._diagnose(j // self.io_per_tick, result[1])
        return self._sent_duty(result[2])

    def _can_cycle(self, k: int, s, realtime: bool) -> Outgoing:
        """The CAN-cycle part of tick k on the two-rate bench: command and peer status of tick k-1, mode
        logic, coupling; the current reference it decides is held over the tick. Returns the status frame."""
        self._read_network(k, realtime)
        gates_on, iq_demand, coupling_on = self._decide()
        id_meas, iq_meas = park(*clarke(s.Ia, s.Ib, s.Ic), s.ThetaE)
        comp = self.coupling.step(iq_meas, self.peer_iq, coupling_on)
        self.held_reference = (gates_on, iq_demand + comp if gates_on else 0.0)
        return self._status_frame(k, iq_meas, id_meas, self.held_reference[1])

    def _decide(self) -> tuple[bool, float, bool]:
        """(gates on, own q-current demand in A, coupling enabled) from the command and the peer."""
        if self.cmd is None:
            self.state = EcuState.INIT
            return False, 0.0, False
        if self.cmd_age > self.command_timeout:
            self.state = EcuState.GATES_OFF
            return False, 0.0, False
        mode = int(self.cmd["Mode"])
        demand = float(self.cmd[f"IqDemand{self.index}"])
        if self.fault_code == FAULT_OVERCURRENT:  # the driver has latched the gates off: so does the ECU
            self.state = EcuState.FAULT
            return False, 0.0, False
        if mode == Mode.SAFE_STOP:
            self.state = EcuState.GATES_OFF
            return False, 0.0, False
        if mode in (Mode.SINGLE_ECU1, Mode.SINGLE_ECU2) and mode != self.index:
            done = int(self.cmd["LoadTransferStep"]) >= self.transfer_steps and abs(demand) < 1e-9
            if done and self.detector is not None and self.detector.leg_test_pending:
                if self.detector.start_leg_test():  # open switch or open leg: a d-axis test, gates on
                    self.foc.reset()
                done = False
            self.state = EcuState.GATES_OFF if done else EcuState.HANDOVER
            return (not done), demand, False
        peer_fresh = self.peer_age <= self.peer_timeout
        coupling_on = mode == Mode.DUAL and bool(int(self.cmd["CouplingEnable"])) and peer_fresh
        if self.fault_code:
            self.state = EcuState.FAULT
        elif mode == Mode.DUAL and not peer_fresh:
            self.state = EcuState.DEGRADED
        else:
            self.state = EcuState.RUN
        return True, demand, coupling_on

    def _duty_tag(self, tag: int) -> int:
        """ECUx_Duty's Tick field of `tag` (the CAN tick on the single-rate bench, else the io period index)."""
        return (
            tag & self._duty_tick_mask
            if self._duty_tick_mask
            else tick_field(self.proto, self.duty_name, tag)
        )

    def _duty_frame(self, tag: int, gates_on: bool, da: float, db: float, dc: float) -> Outgoing:
        """ECUx_Duty tagged `tag` with these duties (before the first sample: mid duties, gates off)."""
        counter = self._duty_sender.counter
        return self._sent_duty(
            self._pack_duty(self._duty_kernel, gates_on, self._duty_tag(tag), da, db, dc, counter)
        )

    def _sent_duty(self, packed: bool) -> Outgoing:
        """The duty frame the kernels just built (`ecu_kernel`) with the sender's alive counter: the
        sender counts it. Not `packed` (a value outside its raw range): the record codec names it (raises)."""
        if not packed:
            self.proto.record_codec(self.duty_name).encode_saturating(*self._duty_kernel.values())
            raise AssertionError(
                "the record codec encoded what the frame kernel could not"
            )  # pragma: no cover
        self._duty_sender.frame_sent()
        return _tuple_new(
            Outgoing, (self.duty_name, self._duty_id, bytes(self._duty_kernel.out), self._duty_fd)
        )

    def _status_frame(self, k: int, iq: float, id_: float, iq_ref: float) -> Outgoing:
        status_name = f"ECU{self.index}_Status"
        sample = self.sample
        reported = self.fault_code or (
            FAULT_SUPERVISOR_LOST if self.cmd is not None and self.cmd_age > self.command_timeout else 0
        )
        return self.encode(
            status_name,
            {
                "Tick": tick_field(self.proto, status_name, k),
                "IqMeas": iq,
                "IdMeas": id_,
                "IqRef": iq_ref,
                "OmegaM": float(sample.OmegaM) if sample is not None else 0.0,
                "ThetaM": float(sample.ThetaM) if sample is not None else 0.0,
                "FaultCode": reported,
                "State": self.state,
                "Controller": self.controller_code,
                "Coupling": self.coupling_code,
            },
            saturate=True,
        )

    def stats(self) -> dict:
        out = super().stats()
        out["e2e"] = {
            "SUP_MotorCmd": self.cmd_rx.counts.as_dict(),
            self.peer_name: self.peer_rx.counts.as_dict(),
            self.sense_name: self.sense_rx.counts.as_dict(),
        }
        out["sensor_holds"] = self.sensor_holds
        out["detector_untrusted_samples"] = self.schedule.untrusted
        out["fault_code"] = self.fault_code
        out["fault_tick"] = self.fault_tick
        return out
