"""Host one node's logic on a python-can bus: receive, schedule ticks, send; never die silently.

One thread per node and no python-can `Notifier`: the host's own loop calls `bus.recv()`, hands every
frame to the logic (which counts and ignores bad traffic), and runs tick k when the clock rule allows:

- lockstep: when the logic has every input of tick k (tagged frames, docs/design.md) that the scenario's
  fault schedule (`emulator.runner.fault_schedule`) says will come, waiting for each as long as it takes;
  an input the schedule removes (a dropped or delayed frame, a dead or frozen sender) is noted at once and
  not waited for, and the node's own kill / freeze acts at its own tick k, as offline. The wall-clock
  `lockstep_timeout_s` only detects an absence nobody scheduled (a crashed node): the input is then held
  and counted, and so is the event (`lockstep_unscheduled_timeouts`: such a run is not reproducible);
- realtime: at once, on the newest trigger frame, with whatever inputs arrived (zero-order hold). A
  trigger that waited in the socket longer than STALE_FRAME_S (the node was stalled: its vCPU gone) means
  more is queued behind it: the host takes all of that first and runs the newest tick only, counting the
  ticks it passed over (`realtime_ticks_skipped`; a two-rate ECU drains the same way, then takes the
  newest io period by its own rule, see `_run_io`). Stepping through the backlog instead ran the current law
  on tens of stale samples in a burst (taken while the plant's watchdog had the gates open: zero current),
  which wound it up; on resumption the gate drivers tripped at 80 A (scripts/bench_realtime.py, a 60 s run
  ended so after an ECU stall of about 30 ms).

An exception inside the logic is caught, counted and its first traceback kept for nodes.json; the node
goes on with the next frame. That is how a handler bug is reported instead of silently killing a reader
thread, as one exception does in python-can's Notifier.
"""

from __future__ import annotations

import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field

from emulator.nodes.base import NodeLogic, Outgoing
from emulator.protocol import Protocol, ProtocolError
from emulator.protocol.bench import (
    BENCH_RUNNING,
    BENCH_STOPPING,
    BENCH_WAITING,
    BenchTickDecoder,
)
from emulator.runner.fault_schedule import Arrival, FaultSchedule, NodeFaultPlan

#: realtime: a trigger frame older than this (s, its receive timestamp against the wall clock) was queued
#: while the node was stalled: the host drains the socket before running a tick (module docstring). A
#: frame's delivery takes tens of us, a late wake-up in this VM about 100 us
STALE_FRAME_S = 300e-6
#: realtime: at most this many queued frames are taken in one drain, so that a flood cannot hold a tick
DRAIN_LIMIT = 512
#: a node answers the plant's handshake pings with its hello at most this often (s): 100 ms, the
#: heartbeat's GenMsgCycleTime, minus a margin for the ping period's jitter
HELLO_MIN_INTERVAL_S = 0.09


@dataclass
class HostStats:
    frames_sent: int = 0
    send_errors: int = 0
    handler_errors: int = 0
    first_error: str | None = None
    ticks_run: int = 0
    cpu_s: float = 0.0  # CPU time of the node's own thread (time.thread_time), s
    start_wall: float = 0.0
    end_wall: float = 0.0
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        """The counters of nodes.json."""
        return {
            "frames_sent": self.frames_sent,
            "send_errors": self.send_errors,
            "handler_errors": self.handler_errors,
            "first_error": self.first_error,
            "ticks_run": self.ticks_run,
            "cpu_s": self.cpu_s,
            "wall_s": self.end_wall - self.start_wall,
            **self.extra,
        }


def wake_queued(bus) -> None:
    """A host leaves its loop: a bus that defers its receivers' wake-ups to its owner's next blocking
    receive (`local` in lockstep, `emulator.runner.localbus`) wakes them now."""
    wake = getattr(bus, "wake_queued", None)
    if wake is not None:
        wake()


def node_receive_ids(logic: NodeLogic) -> frozenset[int]:
    """What a non-clock node's bus must deliver: the messages its logic consumes and the bench clock."""
    return logic.consumed_frame_ids() | {logic.proto.frame_id("PLANT_Tick")}


def plant_receive_ids(logic: NodeLogic, expected_hellos) -> frozenset[int]:
    """What the plant's bus must deliver: the messages its logic consumes and the hellos it waits for."""
    return logic.consumed_frame_ids() | {logic.proto.frame_id(name) for name in expected_hellos}


class NodeHost:
    """Runs a non-clock node (ecu, supervisor, injector) on a bus until the bench stops."""

    def __init__(
        self,
        logic: NodeLogic,
        bus,
        *,
        realtime: bool,
        lockstep_timeout_s: float,
        stop_event: threading.Event | None = None,
        hello_name: str | None = None,
        poll_s: float = 0.01,
        schedule: FaultSchedule | None = None,
        late_tick_offset: int = 0,
        node_name: str | None = None,
    ) -> None:
        """`schedule`: the scenario's fault schedule (lockstep); None waits for every missing input until
        the timeout. `late_tick_offset`: the tick, after a delayed frame's release tick, at which this
        host's logic uses it (1 for the plant, see `FaultSchedule.late_frames`). `node_name`: the bench node
        this host runs, whose node faults it executes (default: the logic's name; a user's own logic
        standing in for a node may have another)."""
        self.logic = logic
        self.bus = bus
        self.proto: Protocol = logic.proto
        self.realtime = realtime
        self.lockstep_timeout_s = lockstep_timeout_s
        self.stop_event = stop_event or threading.Event()
        self.hello_name = hello_name
        self.poll_s = poll_s
        self.stats = HostStats()
        self.bench_state = BENCH_WAITING
        self.frozen_until = 0.0
        self.killed = False
        self._tick_decoder = BenchTickDecoder(self.proto)
        self._last_handshake_hello = -1e9
        self._wait_started: float | None = None
        self._newest_bench_tick = -1  # the newest PLANT_Tick (running) seen
        self.schedule = None if realtime else schedule
        self.plan = (
            self.schedule.nodes.get(node_name or logic.name, NodeFaultPlan())
            if self.schedule is not None
            else NodeFaultPlan()
        )
        #: tick -> [(message, tag)]: delayed frames this logic uses at that tick (lockstep waits for them)
        self._late: dict[int, list[tuple[str, int]]] = (
            self.schedule.late_frames(
                [n for n, offset in logic.inputs.items() if offset is not None], late_tick_offset
            )
            if self.schedule is not None
            else {}
        )
        if not realtime:
            self.stats.extra["lockstep_unscheduled_timeouts"] = 0

    # ------------------------------------------------------------------ node faults (threads)
    def kill(self) -> None:
        """Stop at once, as a killed process would (the loop ends at its next frame or poll)."""
        self.killed = True

    def freeze(self, duration_s: float) -> None:
        """Receive and run nothing for `duration_s` of wall time, as a SIGSTOPped process."""
        self.frozen_until = time.monotonic() + duration_s

    # ------------------------------------------------------------------ sending
    def send(self, outgoing: list[Outgoing]) -> None:
        import can

        message = can.Message
        send = self.bus.send
        for _, frame_id, data, is_fd in outgoing:
            # Message(timestamp, arbitration_id, is_extended_id, is_remote_frame, is_error_frame, channel,
            # dlc, data, is_fd, is_rx, bitrate_switch): python-can 4's order, positional (1.2-2.2 us against
            # 2.9-4.0 us with keywords, per frame; 4 io frames per io period at 20 kHz)
            msg = message(0.0, frame_id, False, False, False, None, None, data, is_fd, True, is_fd)
            try:
                send(msg)
                self.stats.frames_sent += 1
            except (can.CanError, OSError):
                self.stats.send_errors += 1

    def _guard(self, fn: Callable, *args):
        try:
            return fn(*args)
        except Exception:  # a bug in the logic is reported, never fatal to the host
            self.stats.handler_errors += 1
            if self.stats.first_error is None:
                self.stats.first_error = traceback.format_exc(limit=8)
            return None

    def _on_bench_tick(self, data: bytes) -> None:
        bench_tick = self._tick_decoder.decode(data)
        state = bench_tick.state
        if state == BENCH_WAITING and self.bench_state == BENCH_WAITING:
            outgoing = list(self._guard(self.logic.on_handshake) or [])
            now = time.monotonic()
            # the hello answers the plant's handshake pings (every 50 ms) at most once per heartbeat period
            if self.hello_name is not None and now - self._last_handshake_hello >= HELLO_MIN_INTERVAL_S:
                self._last_handshake_hello = now
                outgoing.append(self.logic.hello(name=self.hello_name))
            self.send(outgoing)
        elif state == BENCH_RUNNING:
            self.bench_state = BENCH_RUNNING
            self._newest_bench_tick = max(self._newest_bench_tick, bench_tick.tick)
            self._guard(self.logic.on_bench_tick, bench_tick.tick)
            self.send(self._guard(self.logic.heartbeat, bench_tick.tick, self.hello_name) or [])
        elif state == BENCH_STOPPING:
            self.bench_state = BENCH_STOPPING

    # ------------------------------------------------------------------ the loop
    def _dispatch_frame(self, msg, now_tick: int) -> None:
        """One received frame: the bench clock to the host, everything else to the logic."""
        if msg is None or msg.is_error_frame or msg.is_remote_frame:
            return
        if self._tick_decoder.matches(msg.arbitration_id, msg.is_extended_id):
            try:
                self._on_bench_tick(bytes(msg.data))
            except ProtocolError:
                self.logic.rx.bad_payload += 1
        elif msg.is_extended_id:
            self.logic.rx.unknown_id += 1
        else:
            self._guard(self.logic.receive, msg.arbitration_id, bytes(msg.data), now_tick)

    def _running(self) -> bool:
        """Not stopped, not at the bench's end, not killed; a frozen host sleeps here until it thaws."""
        while self.frozen_until and not self.stop_event.is_set():
            remaining = self.frozen_until - time.monotonic()
            if remaining <= 0:
                self.frozen_until = 0.0
                break
            time.sleep(min(remaining, 0.05))
        return not self.stop_event.is_set() and self.bench_state != BENCH_STOPPING and not self.killed

    def still_coming(self, missing: list[str], index: int, k: int | None = None) -> list[str]:
        """Lockstep: of the inputs `missing` at `index` (a tick, or an io period for io inputs), those the
        fault schedule says will still come (a stand-in counts once it has arrived), plus, at tick `k`, the
        delayed frames due then that have not arrived yet. Without a schedule: all of `missing`."""
        if self.schedule is None:
            return missing
        logic = self.logic
        waiting = []
        for name in missing:
            due = index + (logic.inputs[name] or 0)
            fate = self.schedule.arrival(name, due)
            if fate is Arrival.COMES or (fate is Arrival.STAND_IN and not logic.has_stand_in(name)):
                waiting.append(name)
        if k is not None and k in self._late:
            waiting += [name for name, tag in self._late[k] if not logic.has_frame(name, tag)]
        return waiting

    def note_unscheduled_timeout(self, missing: list[str]) -> None:
        """A lockstep wait ran into the wall-clock timeout for an absence no fault scheduled: hold and count
        the inputs (`NodeLogic.note_timeout`) and the event."""
        self.logic.note_timeout(missing)
        self.stats.extra["lockstep_unscheduled_timeouts"] += 1

    def _waited_for(self, missing: list[str], k: int) -> bool:
        """Lockstep: whether tick k may run: nothing `missing` is still coming (what the fault schedule
        removes is noted at once, as offline), or the wait for it (started at the first call that found it
        missing) has reached `lockstep_timeout_s` of wall time (an unscheduled absence, counted)."""
        waiting = self.still_coming(missing, k, k) if missing or k in self._late else missing
        if waiting:
            now = time.monotonic()
            if self._wait_started is None:
                self._wait_started = now
            if now - self._wait_started < self.lockstep_timeout_s:
                return False
            self.note_unscheduled_timeout(missing)
        elif missing:
            self.logic.note_timeout(missing)
        self._wait_started = None
        return True

    def _trigger_absent(self, name: str | None, tag: int, k: int | None) -> bool:
        """Lockstep: the trigger frame tagged `tag` will not come (the schedule), so its tick / io period
        runs without it, as offline; at tick `k`'s start only once PLANT_Tick(k) has been seen (the node's
        heartbeat and node faults of tick k go with that frame)."""
        if self.schedule is None or name is None or (k is not None and self._newest_bench_tick < k):
            return False
        return self.schedule.arrival(name, tag) is Arrival.ABSENT

    def _killed_by_schedule(self, k: int) -> bool:
        """Lockstep: the node's own node_kill at tick k: it stops before running it (`killed`)."""
        if self.plan.killed_at(k):
            self.killed = True
            self.stats.extra["killed_at_tick"] = k
            return True
        return False

    def run(self) -> HostStats:
        self.stats.start_wall = time.time()
        cpu0 = time.thread_time()
        try:
            if self.logic.io_trigger is not None:
                self._run_io()
            else:
                self._run_ticks()
        finally:
            self.stats.cpu_s = time.thread_time() - cpu0
            self.stats.end_wall = time.time()
            wake_queued(self.bus)
        return self.stats

    def _drain(self, now_tick: int):
        """Realtime: dispatch what is queued (at most DRAIN_LIMIT frames), in order; returns the newest
        PLANT_Tick among them, or None."""
        recv = self.bus.recv
        newest_tick = None
        for _ in range(DRAIN_LIMIT):
            queued = recv(timeout=0)
            if queued is None:
                break
            self._dispatch_frame(queued, now_tick)
            if self._tick_decoder.matches(queued.arbitration_id, queued.is_extended_id):
                newest_tick = queued
        return newest_tick

    def _drain_stale(self, msg, now_tick: int) -> None:
        """Realtime: when `msg` (just dispatched) waited in the socket longer than STALE_FRAME_S, take what
        is queued behind it, so that the tick runs on the newest inputs."""
        if msg is not None and time.time() - msg.timestamp > STALE_FRAME_S:
            self._drain(now_tick)

    def _nap_after(self, msg, now_tick: int) -> None:
        """Realtime, a node without a trigger (the injector): after a running PLANT_Tick, take what is
        queued behind it, then sleep as long as its logic has nothing due (`realtime_nap_s`, counted from
        the newest PLANT_Tick's arrival). The frames meanwhile queue in the socket without waking it, and
        are taken in order after the nap. A stop ends it."""
        if self.bench_state != BENCH_RUNNING or not self._tick_decoder.matches(
            msg.arbitration_id, msg.is_extended_id
        ):
            return
        newest = self._drain(now_tick)  # the backlog of the last nap: the nap starts at its end
        newest = msg if newest is None else newest
        if self.bench_state != BENCH_RUNNING:
            return
        nap_s = self._guard(self.logic.realtime_nap_s, self._newest_bench_tick) or 0.0
        nap_s -= time.time() - newest.timestamp
        if nap_s > 0.0:
            self.stop_event.wait(nap_s)
            self.stats.extra["realtime_naps"] = self.stats.extra.get("realtime_naps", 0) + 1

    def _run_ticks(self) -> None:
        k = 0
        logic = self.logic
        skipped = 0
        while self._running():
            msg = self.bus.recv(timeout=self.poll_s)
            self._dispatch_frame(msg, k)
            if self.realtime and logic.trigger is None and msg is not None:
                self._nap_after(msg, k)
            if logic.trigger is None or (
                logic.last_tick_seen < k and not self._trigger_absent(logic.trigger, k, k)
            ):
                continue
            if self.realtime:
                self._drain_stale(msg, k)
                skipped += logic.last_tick_seen - k
                k = logic.last_tick_seen
            elif self._killed_by_schedule(k):
                break
            elif self.plan.frozen_at(k):  # a frozen node runs nothing (it still receives): as offline
                k += 1
                continue
            elif not self._waited_for(logic.missing_inputs(k), k):
                continue
            outgoing = self._guard(logic.step, k, self.realtime)
            if outgoing:
                self.send(outgoing)
            self.stats.ticks_run += 1
            k += 1
        if self.realtime:
            self.stats.extra["realtime_ticks_skipped"] = skipped

    def _run_io(self) -> None:
        """A node stepped per io period (the two-rate ECU, docs/design.md "Two rates"): io period j runs
        once its io trigger tagged j (or later: a lost one is held) has arrived; at the first io period of
        tick k (j = k N) lockstep also waits, with the timeout, for the CAN-cycle inputs of tick k, exactly
        as a single-rate node waits per tick. Realtime: at once, on the newest io trigger frame, except that the
        first io period of a tick is never passed over (it sends the tick's status); io periods passed over
        are counted in `io_periods_skipped`."""
        logic = self.logic
        n_io = logic.io_per_tick
        j = 0
        skipped = 0
        recv = self.bus.recv
        while self._running():
            msg = recv(timeout=self.poll_s)
            self._dispatch_frame(msg, j // n_io)
            if self.realtime:
                self._drain_stale(msg, j // n_io)
            while logic.last_io_seen >= j or self._trigger_absent(
                logic.io_trigger, j, None if j % n_io else j // n_io
            ):
                if self.realtime:  # the newest io period, but never past a tick's first one (its status)
                    boundary = -(-j // n_io) * n_io
                    target = boundary if boundary <= logic.last_io_seen else logic.last_io_seen
                    skipped += target - j
                    j = target
                k, sub = divmod(j, n_io)
                if sub == 0 and not self.realtime:
                    if self._killed_by_schedule(k):
                        break
                    if self.plan.frozen_at(k):  # none of the tick's io periods run (offline's order)
                        j += n_io
                        skipped += n_io
                        continue
                    if not self._waited_for(logic.missing_inputs(k), k):
                        break  # receive more, then look again
                outgoing = self._guard(logic.io_step, j, self.realtime)
                if outgoing:
                    self.send(outgoing)
                if sub == 0:
                    self.stats.ticks_run += 1
                j += 1
        self.stats.extra["io_periods_run"] = j - skipped
        if self.realtime:
            self.stats.extra["io_periods_skipped"] = skipped
