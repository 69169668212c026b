"""Lockstep in threads: every bench thread on one CPU, the least loaded one, re-chosen while the run goes,
under the SCHED_BATCH policy.

The threads of one interpreter run Python one at a time (the GIL), and a lockstep hand-off wakes the next
node the moment the current one blocks. A wake-up across CPUs costs an inter-processor interrupt and, when
the other CPU idles, its wake from idle: on this project's 2-CPU machine (shared with other work) a lock
release that wakes a thread on the other CPU took 15 us against 0.7 us on the same one, and a ring of 4
threads passing a lock with 5 us of work each took 14-44 us per hand-off left to the OS against 8-16 us on
one CPU (8-10 on the less loaded one). So the bench's threads share one CPU.

Which one: the one with the least load from other processes. `/proc/stat` gives each CPU's busy time
(steal included: time a virtual machine's host took); this process's own CPU time is the part of the
chosen CPU's load that is ours. `rebalance()`, called every 0.2 s, looks every 0.2-0.6 s (at random, so
that two benches on one CPU do not both move at once) and moves every bench thread to another CPU when
that one has at least `MOVE_MARGIN` of a CPU less foreign load (another program started on ours): each
thread of this process pinned to the old CPU, which includes the threads the bench's threads started
(they inherit the affinity: the gateway's pumps, the trace writer). Where the OS allows no affinity, or
there is only one CPU, nothing is pinned and that is said. Realtime runs are not pinned.

SCHED_BATCH (no privilege needed): a thread woken by a frame does not preempt the thread that woke it, which
is about to block and hand over the interpreter lock anyway; preempting it costs two context switches and a
wake-up for the lock per hand-off (the ring of 4 threads: 9.8-11.8 us per hand-off against 13.8-14.1 us
under SCHED_OTHER, left to the OS; 7.7-11.9 against 11.1-16.1 on one CPU).
"""

from __future__ import annotations

import os
import random
import threading
import time

#: another CPU must have this much less foreign load (fraction of one CPU) before the threads move there
MOVE_MARGIN = 0.25
#: how often `rebalance` looks, at random within these bounds (s of wall time)
REBALANCE_S = (0.2, 0.6)


def _cpu_times() -> dict[int, tuple[float, float]]:
    """Per CPU: (busy, total) clock ticks since boot, from /proc/stat (busy: all but idle and iowait)."""
    out = {}
    with open("/proc/stat", encoding="ascii") as f:
        for line in f:
            if not line.startswith("cpu") or line.startswith("cpu "):
                continue
            name, *fields = line.split()
            values = [float(v) for v in fields[:8]]
            total = sum(values)
            out[int(name[3:])] = (total - values[3] - values[4], total)
    return out


class OneCpu:
    """Places the threads that call `place_current_thread()` (each at its start): on one CPU (`enabled`),
    under SCHED_BATCH (`batch`)."""

    def __init__(self, enabled: bool = True, batch: bool = True) -> None:
        self._lock = threading.Lock()
        self.batch = batch and hasattr(os, "SCHED_BATCH")
        self.policy = "SCHED_BATCH" if self.batch else "SCHED_OTHER"
        try:
            allowed = sorted(os.sched_getaffinity(0))
            self._last = _cpu_times()
        except (AttributeError, OSError):  # no affinity or no /proc/stat (not Linux)
            allowed, self._last = [], {}
        self.allowed = [c for c in allowed if c in self._last]
        self.enabled = enabled and len(self.allowed) > 1
        self.cpu: int | None = None
        self.cpus_used: list[int] = []
        self.moves = 0
        self.reason = None if self.enabled else ("not asked for" if not enabled else "one CPU or no affinity")
        self._own_cpu_s = time.process_time()
        self._rng = random.Random()  # its own: the timing of the looks touches no one else's random state
        self._next_look = time.monotonic() + self._rng.uniform(*REBALANCE_S)
        if self.enabled:
            self._move(self._least_loaded(None, wait_s=0.02))

    def _least_loaded(self, ours: int | None, wait_s: float = 0.0) -> int:
        """The allowed CPU with the least foreign load since the last call (or over `wait_s` now)."""
        if wait_s:
            self._last = _cpu_times()
            self._own_cpu_s = time.process_time()
            time.sleep(wait_s)
        now = _cpu_times()
        own = time.process_time() - self._own_cpu_s
        self._own_cpu_s += own
        hz = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
        loads = {}
        for cpu in self.allowed:
            busy0, total0 = self._last.get(cpu, (0.0, 0.0))
            busy1, total1 = now.get(cpu, (busy0, total0))
            span = total1 - total0
            busy = busy1 - busy0 - (own * hz if cpu == ours else 0.0)
            loads[cpu] = max(0.0, busy) / span if span > 0 else 0.0
        self._last = now
        best = min(loads, key=lambda c: (loads[c], c))
        if ours is not None and loads[best] + MOVE_MARGIN > loads[ours]:
            return ours
        return best

    def _move(self, cpu: int) -> None:
        with self._lock:
            if cpu == self.cpu:
                return
            if self.cpu is not None:
                self.moves += 1
            old, self.cpu = self.cpu, cpu
            self.cpus_used.append(cpu)
            if old is None:
                return
            for name in os.listdir("/proc/self/task"):
                tid = int(name)
                try:
                    if os.sched_getaffinity(tid) == {old}:
                        os.sched_setaffinity(tid, {cpu})
                except OSError:  # the thread has ended meanwhile
                    pass

    def place_current_thread(self) -> None:
        """Called by each bench thread as it starts."""
        if self.batch:
            try:
                os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))
            except OSError as exc:
                self.batch = False
                self.policy = f"SCHED_OTHER (SCHED_BATCH refused: {exc})"
        if not self.enabled or self.cpu is None:
            return
        with self._lock:
            try:
                os.sched_setaffinity(threading.get_native_id(), {self.cpu})
            except OSError as exc:
                self.enabled = False
                self.reason = f"affinity refused: {exc}"

    def rebalance(self) -> None:
        """Move every pinned thread to a CPU with clearly less foreign load, if there is one. Looks at a
        random interval of REBALANCE_S: two benches pinned to the same CPU would otherwise both move at the
        same moment, again and again."""
        now = time.monotonic()
        if self.enabled and self.cpu is not None and now >= self._next_look:
            self._next_look = now + self._rng.uniform(*REBALANCE_S)
            self._move(self._least_loaded(self.cpu))

    def report(self) -> dict:
        """For nodes.json: the CPU(s) the bench threads ran on, or why they were not pinned."""
        if not self.enabled:
            return {"pinned": False, "reason": self.reason, "policy": self.policy}
        return {"pinned": True, "cpus": list(self.cpus_used), "moves": self.moves, "policy": self.policy}
