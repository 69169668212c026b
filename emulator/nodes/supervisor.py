"""The steering supervisor: angle loop, per-motor current demand, mode manager, load transfer.

Per tick k: the steering request and vehicle frames of tick k, both ECU statuses of tick k-1 (E2E
checked), and any `FI_FaultNotice` (oracle isolation only). Out: `SUP_MotorCmd` of tick k.

Mode manager (stated once, here):
- dual (0) while both ECUs are valid and fault-free;
- an ECU that reports a fault (`detected`: its own FaultCode; `oracle`: the injector's notice, at the
  fault's tick) starts the logarithmic load transfer (paper eq. 10, `transfer_steps` steps over
  `transfer_duration_s`): the faulty motor's share of the total demand goes 1/2 -> 0 along the log curve,
  the healthy one's 1/2 -> 1; the mode is single-(healthy) from that tick on and the coupling is cut;
- an ECU whose status is lost (no valid frame for `status_timeout_ticks`) has nothing left to hand over:
  single-(other) at once with the whole demand on the other motor;
- both lost or both faulty: safe stop (3), zero demand.
The motor angle is measured from the rack position, theta = G X_r / r_p (gear twist excluded).
"""

from __future__ import annotations

from controllers.steering import Mode
from emulator.nodes.base import NodeLogic, Outgoing
from emulator.nodes.signals import tick_field
from emulator.protocol import Protocol
from emulator.protocol.bench import other_motor
from emulator.scenario import Scenario

#: ECUx_Status.FaultCode values that mean "this motor's drive is faulty" (open switches/phases, overcurrent);
#: 12..15 (input lost, supervisor lost, peer lost, internal) are communication states, not motor faults
MOTOR_FAULT_CODES = (1, 11)


class SupervisorLogic(NodeLogic):
    name = "supervisor"
    inputs = {
        "PLANT_SteerReq": 0,
        "PLANT_Vehicle": 0,
        "ECU1_Status": -1,
        "ECU2_Status": -1,
        "FI_FaultNotice": None,
    }
    trigger = "PLANT_SteerReq"

    def __init__(
        self,
        proto: Protocol,
        scenario: Scenario,
        angle_controller,
        shaper,
        splitter,
        rack_to_motor_rad_per_m: float,
    ) -> None:
        super().__init__(proto)
        self.tick_s = scenario.tick_s
        self.ratio = scenario.steering.ratio
        self.isolation = scenario.isolation
        self.timeout = scenario.supervisor.status_timeout_ticks
        self.coupling_kind = scenario.coupling
        self.angle = angle_controller
        self.shaper = shaper
        self.splitter = splitter
        self.rack_to_motor = rack_to_motor_rad_per_m
        self.status_rx = {m: proto.receiver(f"ECU{m}_Status", self.timeout * self.tick_s) for m in (1, 2)}
        self.steer_rx = proto.receiver("PLANT_SteerReq", self.timeout * self.tick_s)
        self.vehicle_rx = proto.receiver("PLANT_Vehicle", self.timeout * self.tick_s)
        self.age = {1: 1 << 30, 2: 1 << 30}
        self.seen = {1: False, 2: False}
        self.reported_fault = {1: 0, 2: 0}
        self.oracle_faults: list[tuple[int, int]] = []
        self.faulty: int | None = None
        self.both_faulty = False  # the other motor reported a fault too: nothing left to steer with
        self.fault_tick: int | None = None
        self.lost = {1: False, 2: False}
        self.mode = int(Mode.DUAL)
        self.steer = 0.0
        self.rack_x = 0.0
        self.mode_changes: list[dict] = []

    def _read_statuses(self, k: int, realtime: bool) -> None:
        for m in (1, 2):
            status = self.consume(f"ECU{m}_Status", self.status_rx[m], k, realtime)
            if status is not None:
                code = int(status["FaultCode"])
                self.reported_fault[m] = code if MOTOR_FAULT_CODES[0] <= code <= MOTOR_FAULT_CODES[1] else 0
                self.age[m], self.seen[m] = 0, True
            else:
                self.age[m] += 1

    def _read_plant(self, k: int, realtime: bool) -> None:
        steer = self.consume("PLANT_SteerReq", self.steer_rx, k, realtime)
        if steer is not None:
            self.steer = float(steer["SteerAngle"])
        vehicle = self.consume("PLANT_Vehicle", self.vehicle_rx, k, realtime)
        if vehicle is not None:
            self.rack_x = float(vehicle["RackPos"])
        for notice in self.events("FI_FaultNotice", k, realtime):
            self.oracle_faults.append((int(notice["Tick"]), int(notice["Motor"])))

    def _update_mode(self, k: int) -> None:
        for m in (1, 2):
            if self.seen[m] and self.age[m] > self.timeout:
                self.lost[m] = True
            elif self.age[m] == 0:
                self.lost[m] = False
        if self.isolation == "oracle":
            candidates = [m for tick, m in self.oracle_faults if tick <= k]
        else:
            candidates = [m for m in (1, 2) if self.reported_fault[m]]
        if self.faulty is None and candidates:
            self.faulty, self.fault_tick = candidates[0], k
        if self.faulty is not None and any(m != self.faulty for m in candidates):
            self.both_faulty = True
        before = self.mode
        if (
            (self.lost[1] and self.lost[2])
            or (self.faulty and self.lost[other_motor(self.faulty)])
            or self.both_faulty
        ):
            self.mode = Mode.SAFE_STOP
        elif self.lost[1]:
            self.mode = Mode.SINGLE_ECU2
        elif self.lost[2]:
            self.mode = Mode.SINGLE_ECU1
        elif self.faulty is not None:
            self.mode = Mode.SINGLE_ECU2 if self.faulty == 1 else Mode.SINGLE_ECU1
        else:
            self.mode = int(Mode.DUAL)
        if self.mode != before:
            # a faulty ECU hands its load over along the log curve; a lost one has nothing to hand over
            handover = self.faulty is not None and not self.lost[self.faulty]
            self.splitter.set_mode(self.mode, k * self.tick_s, transfer=handover)
            self.mode_changes.append({"tick": k, "mode": self.mode})

    def step(self, k: int, realtime: bool = False) -> list[Outgoing]:
        self._read_plant(k, realtime)
        self._read_statuses(k, realtime)
        self._update_mode(k)
        ref, ref_rate = self.shaper.step(self.ratio * self.steer)
        measured = self.rack_to_motor * self.rack_x
        total = 0.0
        if self.mode != Mode.SAFE_STOP:
            total = self.angle.step(ref, measured, None, ref_rate)
        iq1, iq2, step = self.splitter.split(total, k * self.tick_s)
        return [
            self.encode(
                "SUP_MotorCmd",
                {
                    "Tick": tick_field(self.proto, "SUP_MotorCmd", k),
                    "Mode": self.mode,
                    "IqDemand1": iq1,
                    "IqDemand2": iq2,
                    "CouplingEnable": int(self.mode == Mode.DUAL and self.coupling_kind != "none"),
                    "LoadTransferStep": min(step, 15),
                    "ECU1E2EState": int(self.status_rx[1].state),
                    "ECU2E2EState": int(self.status_rx[2].state),
                    "MotorAngleRef": ref,
                },
                saturate=True,
            )
        ]

    def stats(self) -> dict:
        out = super().stats()
        out["e2e"] = {f"ECU{m}_Status": self.status_rx[m].counts.as_dict() for m in (1, 2)}
        out["mode_changes"] = list(self.mode_changes)
        out["faulty_motor"] = self.faulty
        out["fault_tick"] = self.fault_tick
        return out
