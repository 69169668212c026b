"""The injector node: executes the scenario's `[[faults]]`.

- `gate_open`: armed over the bus before the run (like a HIL fault-insertion unit programmed with a
  trigger time): `FI_GateFault(Motor, OpenMask, Tick)`; only the plant acts on it, at that tick.
- `oracle` isolation (the paper's): `FI_FaultNotice(Motor, Kind, Tick)` tells the supervisor when and
  where the fault will happen; with `detected` isolation the supervisor is told nothing.
- frame faults: on the wire, by the gateway (`emulator.nodes.wire_faults`), never inside the victim.
- `node_kill` / `node_freeze`: at the fault's tick the injector asks the runner's node control to kill or
  suspend that node's process (SIGKILL / SIGSTOP + SIGCONT) or thread.
"""

from __future__ import annotations

from emulator.nodes.base import NodeLogic, Outgoing
from emulator.nodes.control import NodeControl
from emulator.protocol import Protocol
from emulator.scenario import SWITCHES, Scenario

#: FI_FaultNotice.Kind values (the DBC value table of that signal)
FAULT_KIND_CODES = {"gate_open": 1, "node_kill": 8, "node_freeze": 9}


def open_mask(switches: tuple[str, ...] | list[str]) -> int:
    """S1..S6 -> bit0..bit5."""
    mask = 0
    for name in switches:
        mask |= 1 << SWITCHES.index(name)
    return mask


#: realtime: the injector is awake again this many ticks before its next heartbeat or node fault
NAP_LEAD_TICKS = 2
#: realtime: the longest the injector sleeps at once, s (20 PLANT_Tick frames queue meanwhile at 1 kHz)
MAX_NAP_S = 0.02


class InjectorLogic(NodeLogic):
    name = "injector"
    inputs: dict = {}
    trigger = None

    def __init__(self, proto: Protocol, scenario: Scenario, control: NodeControl | None = None) -> None:
        super().__init__(proto)
        self.scenario = scenario
        self.isolation = scenario.isolation
        self.faults = scenario.faults
        self.control = control
        self._node_faults = sorted(
            ((scenario.tick_of(f.t_s), f) for f in self.faults if f.is_node_fault),
            key=lambda item: item[0],
        )
        self.executed: list[dict] = []

    def on_handshake(self) -> list[Outgoing]:
        frames = []
        for fault in self.faults:
            tick = self.scenario.tick_of(fault.t_s)
            if fault.is_gate_fault:
                frames.append(
                    self.encode(
                        "FI_GateFault",
                        {"Motor": int(fault.motor or 0), "OpenMask": open_mask(fault.switches), "Tick": tick},
                    )
                )
            if self.isolation == "oracle" and fault.kind in FAULT_KIND_CODES:
                motor = fault.motor or (int(fault.node[-1]) if (fault.node or "").startswith("ecu") else 0)
                if motor:
                    mask = open_mask(fault.switches) if fault.is_gate_fault else 0
                    frames.append(
                        self.encode(
                            "FI_FaultNotice",
                            {
                                "Motor": motor,
                                "OpenMask": mask,
                                "Kind": FAULT_KIND_CODES[fault.kind],
                                "Tick": tick,
                            },
                        )
                    )
        return frames

    def on_bench_tick(self, k: int) -> None:
        while self._node_faults and self._node_faults[0][0] <= k:
            tick, fault = self._node_faults.pop(0)
            if self.control is None:
                continue
            node = str(fault.node)
            if fault.kind == "node_kill":
                self.control.kill(node)
            else:
                self.control.freeze(node, fault.duration_s or 0.1)
            self.executed.append({"tick": k, "kind": fault.kind, "node": node})

    def step(self, k: int, realtime: bool = False) -> list[Outgoing]:
        return []

    def realtime_nap_s(self, k: int) -> float:
        """Until NAP_LEAD_TICKS before the next heartbeat (every 100 ms) or node fault, MAX_NAP_S at most:
        in between the injector does nothing with a PLANT_Tick, so it need not wake for each (its CPU per
        tick about halved, docs/design.md "The nodes that compute nothing per tick nap")."""
        due = float("inf")
        if self.hello_name is not None:
            period = self._hello_period_ticks(self.hello_name)
            due = (k // period + 1) * period
        if self._node_faults:
            due = min(due, self._node_faults[0][0])
        ticks = due - k - NAP_LEAD_TICKS
        return min(ticks * self.tick_s, MAX_NAP_S) if ticks > 0 else 0.0

    def stats(self) -> dict:
        out = super().stats()
        out["node_faults_executed"] = list(self.executed)
        return out
