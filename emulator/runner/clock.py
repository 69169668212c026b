"""The bench clock: host of the plant node, in lockstep or realtime.

- lockstep: before publishing tick k the plant waits for the node frames of tick k-1 (duty, status,
  command) that the scenario's fault schedule says will come, as long as it takes; one the schedule
  removes is not waited for (and, as offline, not counted). A wall-time timeout only detects an absence
  nobody scheduled (the frames are then held and counted, and so is the event). The same scenario and
  seed give the same trace on any bus.
- realtime: tick k is published at the absolute monotonic deadline t0 + k * tick_s, never waiting for
  anyone; what arrived is used (zero-order hold). Per-tick lateness (publish time - deadline), deadline
  misses (lateness >= one tick) and command age are recorded.
- realtime overruns: a plant that finds itself `slip_after_s` or more behind a deadline (the host stalled
  it: a VM's vCPU gone for tens of ms) does not run the missed ticks back to back to catch up. That burst
  runs the plant several ticks per ECU answer, its duty watchdog opens the gates and the run is lost
  (scripts/bench_realtime.py, before this rule: 2 of 6 60 s runs ended so after stalls of 24 and 34 ms).
  It moves t0 by the lateness instead (a clock slip: the simulated time pauses with the host), counts it
  and keeps the deadlines absolute from there; the late tick's lateness and miss are recorded as measured,
  and nodes.json's `clock_slips` says how many slips, how long in total and at which ticks.

Before tick 0 the plant runs a handshake on the bus: it sends `PLANT_Tick` with BenchState = waiting until
every expected node has answered with its `*_Hello` (NodeState ready), so no sleep is ever used as
synchronisation and a user can start the nodes by hand in any order.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from emulator.errors import UsageError
from emulator.protocol.bench import BENCH_RUNNING, BENCH_STOPPING, BENCH_WAITING, bench_tick_signals
from emulator.runner.fault_schedule import FaultSchedule
from emulator.runner.host import HostStats, NodeHost, wake_queued

if TYPE_CHECKING:
    from emulator.nodes.plant import PlantLogic

HANDSHAKE_PERIOD_S = 0.05
#: realtime: the last part of the wait before a deadline is spent polling the bus (recv with timeout 0)
#: instead of sleeping, whose wake-up can come tens of us late
SPIN_BEFORE_DEADLINE_S = 50e-6
#: realtime: the plant sleeps (not woken by arriving frames) until this long before a deadline; a sleep
#: in this VM can end about 100 us late (a halted vCPU's wake-up), so the margin leaves the bus wait and the
#: spin above to end the wait on time
WAKE_MARGIN_S = 300e-6
#: how often the plant reports its tick counter to `progress_out`, wall s
PROGRESS_PERIOD_S = 0.2


@dataclass
class ClockStats(HostStats):
    ticks: int = 0
    loop_wall_s: float = 0.0  # wall time from tick 0 to the last tick (handshake excluded), s
    deadline_misses: int | None = None
    lateness_us: list[float] = field(default_factory=list)
    #: two-rate bench: the io rate asked for (`ecu.current_loop_hz`), the io periods run, and in realtime
    #: each io period's lateness (us) against its deadline t0 + j / current_loop_hz
    current_loop_hz: float | None = None
    io_periods: int = 0
    io_deadline_misses: int | None = None
    io_lateness_us: list[float] = field(default_factory=list)
    realtime: bool = False
    tick_s: float = 1e-3
    #: realtime: the clock slips (module docstring): the ticks at which t0 moved and by how much, s
    slip_ticks: list[int] = field(default_factory=list)
    slip_s: list[float] = field(default_factory=list)

    def as_dict(self) -> dict:
        out = super().as_dict()
        out.update(
            ticks=self.ticks,
            loop_wall_s=self.loop_wall_s,
            deadline_misses=self.deadline_misses,
            tick_lateness_us=self.lateness_summary(),
        )
        if self.realtime:
            out["clock_slips"] = self.clock_slips()
        if self.current_loop_hz is not None:
            out["io_link"] = self.io_link()
        return out

    def io_link(self) -> dict:
        """The io rate asked for and the one actually run: in lockstep the simulated rate (exact by
        construction: every io period is run, waiting for its inputs) and the wall-time speed; in realtime
        io periods per second of wall time, the io deadline misses (lateness >= one io period) and the
        lateness summary."""
        simulated_s = self.ticks * self.tick_s
        out: dict = {
            "current_loop_hz": self.current_loop_hz,
            "io_periods": self.io_periods,
            "clock": "realtime" if self.realtime else "lockstep",
        }
        if self.realtime:
            out["current_loop_hz_run"] = self.io_periods / self.loop_wall_s if self.loop_wall_s > 0 else None
            out["io_deadline_misses"] = self.io_deadline_misses
            out["io_lateness_us"] = self.lateness_summary(self.io_lateness_us)
        else:
            out["current_loop_hz_run"] = self.io_periods / simulated_s if simulated_s > 0 else None
            out["realtime_factor"] = simulated_s / self.loop_wall_s if self.loop_wall_s > 0 else None
        return out

    def clock_slips(self) -> dict:
        """Realtime: how often the clock slipped, the total slip (ms) and the first ticks with their slips."""
        return {
            "count": len(self.slip_ticks),
            "total_ms": round(1e3 * sum(self.slip_s), 3),
            "first": [[k, round(1e3 * s, 3)] for k, s in zip(self.slip_ticks[:20], self.slip_s[:20])],
        }

    def lateness_summary(self, values: list[float] | None = None) -> dict | None:
        values = self.lateness_us if values is None else values
        if not values:
            return None
        arr = np.asarray(values)
        return {
            "p50": float(np.percentile(arr, 50)),
            "p99": float(np.percentile(arr, 99)),
            "max": float(arr.max()),
        }


class PlantHost(NodeHost):
    """Runs the plant logic as the bench clock."""

    logic: PlantLogic
    stats: ClockStats

    def __init__(
        self,
        logic: PlantLogic,
        bus,
        *,
        realtime: bool,
        lockstep_timeout_s: float,
        n_ticks: int,
        tick_s: float,
        expected_hellos: list[str],
        handshake_timeout_s: float = 120.0,
        stop_event: threading.Event | None = None,
        progress_out=None,
        schedule: FaultSchedule | None = None,
        slip_after_s: float | None = None,
    ) -> None:
        """`progress_out`: a text stream that gets a line `tick K` (ticks done) about every 0.2 s of wall
        time, for a parent process's progress bar. `slip_after_s`: realtime lateness (s) from which the
        clock slips instead of catching up (module docstring); None: it always catches up."""
        super().__init__(
            logic,
            bus,
            realtime=realtime,
            lockstep_timeout_s=lockstep_timeout_s,
            stop_event=stop_event,
            hello_name=None,
            schedule=schedule,
            late_tick_offset=1,
        )
        self.n_ticks = n_ticks
        self.tick_s = tick_s
        if slip_after_s is not None and not slip_after_s > 0:
            raise ValueError(f"slip_after_s must be > 0 or None, got {slip_after_s!r}")
        self.slip_after_s = slip_after_s
        self.expected_hellos = set(expected_hellos)
        self.handshake_timeout_s = handshake_timeout_s
        self.io_per_tick = getattr(logic, "io_per_tick", 1)
        self.io_s = tick_s / self.io_per_tick
        self._t0 = 0.0
        self.stats = ClockStats(realtime=realtime, tick_s=tick_s)
        if not realtime:
            self.stats.extra["lockstep_unscheduled_timeouts"] = 0
        if self.io_per_tick > 1:
            self.stats.current_loop_hz = self.io_per_tick / tick_s
        self._hello_ids = {self.proto.frame_id(name): name for name in expected_hellos}
        self.hellos_seen: set[str] = set()
        self.progress_out = progress_out
        self._next_progress = 0.0

    def _dispatch(self, msg) -> None:
        if msg is None or msg.is_error_frame or msg.is_remote_frame:
            return
        if msg.is_extended_id:
            self.logic.rx.unknown_id += 1
            return
        name = self._hello_ids.get(msg.arbitration_id)
        if name is not None:
            self.hellos_seen.add(name)
            return
        self._guard(self.logic.receive, msg.arbitration_id, bytes(msg.data), self._k)

    def _bench_tick(self, state: int, k: int) -> None:
        self.send([self.logic.encode("PLANT_Tick", bench_tick_signals(k, state))])

    def handshake(self) -> None:
        deadline = time.monotonic() + self.handshake_timeout_s
        next_ping = 0.0
        while not self.expected_hellos <= self.hellos_seen:
            now = time.monotonic()
            if self.stop_event.is_set():
                raise UsageError("the bench was stopped before every node was ready")
            if now > deadline:
                missing = ", ".join(sorted(self.expected_hellos - self.hellos_seen))
                raise UsageError(
                    f"no answer from {missing} within {self.handshake_timeout_s:g} s "
                    "(is every node started on the same bus?)"
                )
            if now >= next_ping:
                self._bench_tick(BENCH_WAITING, 0)
                next_ping = now + HANDSHAKE_PERIOD_S
            self._dispatch(self.bus.recv(timeout=0.01))

    def run(self) -> ClockStats:
        """Handshake, the ticks, then the stopping tick; the run may end early (stop event: a signal or a
        failed node; the plant logic's `end_reason`: divergence). The trace is closed in every case."""
        from emulator.runner.realtime import paused_gc

        self._k = 0
        self.stats.start_wall = time.time()
        try:
            self.handshake()
            cpu0 = time.thread_time()
            with paused_gc():
                loop0 = time.perf_counter()  # after paused_gc's collection (0.09 s of start-up at 20 kHz)
                if self.realtime:
                    self._run_realtime()
                else:
                    self._run_lockstep()
            self.stats.loop_wall_s = time.perf_counter() - loop0
            for _ in range(3):
                self._bench_tick(BENCH_STOPPING, self.n_ticks)
            self.stats.cpu_s = time.thread_time() - cpu0
        finally:
            wake_queued(self.bus)
            self.logic.close()
            self.stats.end_wall = time.time()
            self.stats.ticks = getattr(self.logic, "ticks_done", 0)
        return self.stats

    def _ended(self) -> bool:
        return self.stop_event.is_set() or getattr(self.logic, "end_reason", None) is not None

    def _report_progress(self, k: int) -> None:
        now = time.perf_counter()
        if now >= self._next_progress:
            self._next_progress = now + PROGRESS_PERIOD_S
            try:
                self.progress_out.write(f"tick {k}\n")
                self.progress_out.flush()
            except (OSError, ValueError):  # nobody reads any more: stop reporting, never stop the bench
                self.progress_out = None

    def _tick(self, k: int) -> None:
        self._k = k
        if self.progress_out is not None and not k & 63:
            self._report_progress(k)
        outgoing = self._guard(self.logic.publish, k, self.realtime) or []
        if k < self.n_ticks:
            self._bench_tick(BENCH_RUNNING, k)
            outgoing += self._guard(self.logic.heartbeat, k) or []
        self.send(outgoing)
        if k < self.n_ticks:
            if self.io_per_tick > 1:
                self._io_periods(k)
            else:
                self._guard(self.logic.advance, k)

    def _io_periods(self, k: int) -> None:
        """The N io periods of tick k on the two-rate bench, in the offline runner's order: the sense
        frames of j (those of j = k N went out with the tick's frames), then, in lockstep, the wait for
        the duty frames tagged j-1 (with the timeout; a later frame means a lost one: held, not waited
        for); in realtime the deadline t0 + j / current_loop_hz; then the integration of [t_j, t_j+1)."""
        logic = self.logic
        first = k * self.io_per_tick
        for j in range(first, first + self.io_per_tick):
            if j > first:
                if self.realtime:
                    self._note_io_lateness(self._await_deadline(self._t0 + j * self.io_s))
                self.send(self._guard(logic.io_sample, j) or [])
            if not self.realtime:
                self._await_inputs(logic.missing_io_inputs, j)
            self._guard(logic.io_advance, j, self.realtime)
            self.stats.io_periods += 1
            if logic.end_reason is not None:
                return

    def _await_inputs(self, missing_of: Callable[[int], list[str]], index: int, k: int | None = None) -> None:
        """Lockstep: receive until none of `missing_of(index)` (a tick's or an io period's missing inputs)
        and, at tick `k`, none of the delayed frames due then is still coming (`still_coming`: the fault
        schedule); what it removes is not noted, as offline does not. After the timeout (an unscheduled
        absence) the missing inputs are noted and the event counted."""
        missing = missing_of(index)
        if not missing and k not in self._late:
            return
        started = time.monotonic()
        recv = self.bus.recv
        while self.still_coming(missing, index, k):
            if self.stop_event.is_set():  # the bench is stopping (a signal, a failed node): wait no more
                return
            if time.monotonic() - started >= self.lockstep_timeout_s:
                self.note_unscheduled_timeout(missing)
                return
            self._dispatch(recv(timeout=0.01))
            missing = missing_of(index)

    def _note_io_lateness(self, lateness_s: float) -> None:
        self.stats.io_lateness_us.append(lateness_s * 1e6)
        if lateness_s >= self.io_s:
            self.stats.io_deadline_misses = (self.stats.io_deadline_misses or 0) + 1

    def _run_lockstep(self) -> None:
        for k in range(self.n_ticks + 1):
            if self._ended():
                break
            self._k = k
            self._await_inputs(self.logic.missing_inputs, k, k)
            self._tick(k)

    def _await_deadline(self, deadline: float) -> float:
        """Realtime: sleep while `deadline` (perf_counter s) is more than WAKE_MARGIN_S ahead (the frames
        that arrive meanwhile wait in the socket: nothing needs them before the deadline); then take what
        has arrived, wait in the bus for more until SPIN_BEFORE_DEADLINE_S before the deadline, and poll
        for the rest; returns the lateness (s) at which the wait ended.

        Sleeping through most arrivals instead of waking for each: the plant received 5 frames and woke
        10.5 times per 1 ms tick, 22 us of CPU per recv call in this 2-vCPU VM; sleeping through them
        gives 6 calls, 11 us each (scripts/bench_realtime.py, per-call thread CPU)."""
        recv = self.bus.recv
        clock = time.perf_counter
        remaining = deadline - clock()
        if remaining > WAKE_MARGIN_S:
            time.sleep(remaining - WAKE_MARGIN_S)
        while True:
            remaining = deadline - clock()
            if remaining <= 0:
                msg = recv(timeout=0)
                if msg is None:
                    break
            else:
                wait = remaining - SPIN_BEFORE_DEADLINE_S
                msg = recv(timeout=wait if wait > 0 else 0)
                if msg is None:
                    continue
            self._dispatch(msg)
        return clock() - deadline

    def _run_realtime(self) -> None:
        self.stats.deadline_misses = 0
        if self.io_per_tick > 1:
            self.stats.io_deadline_misses = 0
        self._t0 = time.perf_counter() + 0.01
        slip_after = self.slip_after_s if self.slip_after_s is not None else float("inf")
        for k in range(self.n_ticks + 1):
            if self._ended():
                break
            lateness = self._await_deadline(self._t0 + k * self.tick_s)
            self.stats.lateness_us.append(lateness * 1e6)
            if lateness >= self.tick_s:
                self.stats.deadline_misses += 1
            if lateness >= slip_after:  # a stall, not a slow tick: pause the simulated time with the host
                self._t0 += lateness
                self.stats.slip_ticks.append(k)
                self.stats.slip_s.append(lateness)
            if self.io_per_tick > 1 and k < self.n_ticks:
                self._note_io_lateness(lateness)
            self._tick(k)
