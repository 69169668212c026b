"""What a scenario's faults do to the frames of a run, known before the run: lockstep's schedule.

Lockstep never decides from the wall clock whether a frame will come (docs/design.md, "Lockstep and
modelled faults"): a host asks this schedule, for a message and its tag (the CAN tick, or the io period
on the io segment), whether the frame reaches its receivers. It does not when its sender is killed at or
before that tick or frozen over it, or when a wire-fault rule drops or delays it; it arrives unusable
(a stand-in: a frame whose CRC fails, or a repeat of the previous frame) under frame_corrupt and
frame_repeat. The wire-fault rules are evaluated by `WireFaults.acting_rule`, the same code the
injector's gateway and the offline runner apply, replayed here on the frames each sender will send.

Node faults act at the victim's own tick, as offline (`emulator.runner.offline`): a node killed at tick k
runs no tick from k on (its heartbeat of tick k, sent with PLANT_Tick(k), still goes out); a node frozen at
k for D ticks (`freeze_ticks`) skips the ticks [k, k + D) and still receives (and sends its heartbeats).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

from emulator.nodes.wire_faults import WireFaults
from emulator.protocol import Protocol
from emulator.protocol.bench import DBC_NODE_OF, FAULTABLE_NODES
from emulator.scenario import Scenario

#: a node_freeze without duration_s freezes for this long, s (the injector's default)
DEFAULT_FREEZE_S = 0.1
_NODE_OF_DBC = {dbc: node for node, dbc in DBC_NODE_OF.items()}


class Arrival(enum.Enum):
    """What becomes of one tagged frame on its way to its receivers."""

    COMES = "comes"  #: it arrives, usable: a lockstep host waits for it as long as it takes
    ABSENT = "absent"  #: it never arrives at its tag's tick (sender dead or frozen, dropped, delayed)
    STAND_IN = "stand-in"  #: something arrives in its place that is not usable (corrupt CRC, a repeat)


def freeze_ticks(duration_s: float | None, tick_s: float) -> int:
    """Ticks a node_freeze of `duration_s` (None: DEFAULT_FREEZE_S) suspends its victim: at least one."""
    return max(1, int(round((duration_s or DEFAULT_FREEZE_S) / tick_s)))


@dataclass(frozen=True)
class NodeFaultPlan:
    """One node's own faults in bench ticks: killed from `kill_tick` on; frozen over `frozen` [start, end)."""

    kill_tick: int | None = None
    frozen: tuple[tuple[int, int], ...] = ()

    def killed_at(self, k: int) -> bool:
        return self.kill_tick is not None and k >= self.kill_tick

    def frozen_at(self, k: int) -> bool:
        return any(start <= k < end for start, end in self.frozen)

    def runs(self, k: int) -> bool:
        """Whether the node runs tick k."""
        return not self.killed_at(k) and not self.frozen_at(k)


def node_fault_plans(scenario: Scenario) -> dict[str, NodeFaultPlan]:
    """Every faultable node's plan, in the injector's order (faults by tick; a freeze of a killed node
    does nothing)."""
    faults = sorted((scenario.tick_of(f.t_s), i, f) for i, f in enumerate(scenario.faults) if f.is_node_fault)
    kill: dict[str, int] = {}
    frozen: dict[str, list[tuple[int, int]]] = {}
    for tick, _, fault in faults:
        node = str(fault.node)
        if node in kill:
            continue
        if fault.kind == "node_kill":
            kill[node] = tick
        else:
            frozen.setdefault(node, []).append((tick, tick + freeze_ticks(fault.duration_s, scenario.tick_s)))
    return {node: NodeFaultPlan(kill.get(node), tuple(frozen.get(node, ()))) for node in FAULTABLE_NODES}


@dataclass
class FaultSchedule:
    """The fate of every tagged frame the scenario's faults touch (all others: `Arrival.COMES`)."""

    nodes: dict[str, NodeFaultPlan]
    #: message name -> tags per CAN tick (1, or the io periods per tick for the io-rate messages)
    tags_per_tick: dict[str, int]
    #: message name -> its sender's node name
    sender: dict[str, str]
    #: message name -> {tag: what a wire-fault rule does to that frame}
    wire: dict[str, dict[int, Arrival]] = field(default_factory=dict)
    #: message name -> [(tag, release tick)] of the frames a frame_delay rule holds
    delayed: dict[str, list[tuple[int, int]]] = field(default_factory=dict)
    #: message name -> whether no fault touches it (`arrival`'s shortcut, filled on first use)
    _untouched: dict[str, bool] = field(default_factory=dict, init=False, repr=False, compare=False)

    @classmethod
    def from_scenario(cls, proto: Protocol, scenario: Scenario) -> FaultSchedule:
        plans = node_fault_plans(scenario)
        wire = WireFaults.from_scenario(proto, scenario)
        schedule = cls(
            nodes=plans,
            tags_per_tick={name: wire.tags_per_tick(name) for name in proto.names},
            sender={name: _NODE_OF_DBC.get(proto.sender_of(name), "") for name in proto.names},
        )
        for name in dict.fromkeys(rule.message for rule in wire.rules):
            schedule._replay(wire, proto.frame_id(name), name, scenario.n_ticks)
        return schedule

    def _replay(self, wire: WireFaults, frame_id: int, name: str, n_ticks: int) -> None:
        """Pass the frames `name`'s sender will send, in order, through the rules (their hit counts are this
        replay's own: `wire` is a fresh copy)."""
        per_tick = self.tags_per_tick[name]
        plan = self.nodes.get(self.sender[name], NodeFaultPlan())
        fates = self.wire.setdefault(name, {})
        sent_one = False
        for tag in range(n_ticks * per_tick):
            if not plan.runs(tag // per_tick):
                continue
            rule = wire.acting_rule(frame_id, wire.tag_time_s(name, tag), has_previous=sent_one)
            sent_one = sent_one or rule is None or rule.kind != "frame_drop"  # the gateway forwarded one
            if rule is None or rule.kind == "frame_wrong_value":
                continue  # forwarded (a wrong value still carries a valid CRC and its own tag)
            if rule.kind in ("frame_corrupt", "frame_repeat") and per_tick == 1:
                fates[tag] = Arrival.STAND_IN
            elif rule.kind == "frame_corrupt":
                continue  # an io frame whose CRC fails is filed under its predecessor's tag + 1: present
            else:
                fates[tag] = Arrival.ABSENT
                if rule.kind == "frame_delay" and per_tick == 1:
                    self.delayed.setdefault(name, []).append(
                        (tag, tag // per_tick + wire.release_delay_ticks(rule))
                    )

    def arrival(self, name: str, tag: int) -> Arrival:
        """What becomes of the frame of `name` tagged `tag`."""
        untouched = self._untouched.get(name)
        if untouched is None:
            untouched = self._untouched[name] = self._is_untouched(name)
        if untouched:  # the common case, asked per received frame by a waiting lockstep host
            return Arrival.COMES
        per_tick = self.tags_per_tick.get(name, 1)
        plan = self.nodes.get(self.sender.get(name, ""))
        if plan is not None and not plan.runs(tag // per_tick):
            return Arrival.ABSENT
        fates = self.wire.get(name)
        return fates.get(tag, Arrival.COMES) if fates else Arrival.COMES

    def _is_untouched(self, name: str) -> bool:
        """No fault touches any frame of `name`: no wire-fault fate, and its sender is never killed or
        frozen (the schedule is fixed once built)."""
        plan = self.nodes.get(self.sender.get(name, ""))
        return not self.wire.get(name) and (plan is None or (plan.kill_tick is None and not plan.frozen))

    def late_frames(self, names, receive_tick_offset: int = 0) -> dict[int, list[tuple[str, int]]]:
        """Delayed frames of the messages `names` by the tick at which their receiver uses them: {tick:
        [(name, tag)]}. A node uses a frame released at tick r in its tick r; the plant, whose tick r was
        published before the gateway saw PLANT_Tick(r) and released it, in tick r + 1
        (`receive_tick_offset` = 1)."""
        out: dict[int, list[tuple[str, int]]] = {}
        for name in names:
            for tag, release in self.delayed.get(name, ()):
                out.setdefault(release + receive_tick_offset, []).append((name, tag))
        return out
