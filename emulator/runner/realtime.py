"""Realtime hygiene for a node process or the bench's tick loop, each step only where the OS permits it.

`apply_realtime_hygiene(priority)` (a node process in `--clock realtime`), every step tried on its own and
reported in the node's nodes.json entry under `realtime`, with the reason when it could not be applied:

- `SCHED_FIFO` at `priority` (needs CAP_SYS_NICE or an rtprio limit; the kernel's RT throttling still
  leaves other processes 5 % of each CPU);
- `mlockall(MCL_CURRENT | MCL_FUTURE)`: no page fault in the tick loop (needs CAP_IPC_LOCK or a memlock
  limit);
- timer slack 1 us (`prctl(PR_SET_TIMERSLACK)`): an ordinary process's sleeps otherwise end up to 50 us late;
- CPU affinity, only when asked for (`cpus`): on a machine shared with other work pinning can do harm.

`paused_gc()` freezes the objects built during set-up (`gc.freeze`) and switches the cyclic garbage
collector off for the tick loop (reference counting still frees everything that is not a cycle; a
collection pass over the bench's objects takes milliseconds, a whole tick's budget).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import gc
import os
from collections.abc import Iterable, Iterator

PR_SET_TIMERSLACK = 29
MCL_CURRENT, MCL_FUTURE = 1, 2
TIMER_SLACK_NS = 1000


def _libc():
    return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)


def apply_realtime_hygiene(priority: int, cpus: Iterable[int] | None = None) -> dict:
    """Try each step (module docstring); return what was applied, for nodes.json."""
    report: dict = {}
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        report["scheduler"] = f"SCHED_FIFO priority {priority}"
    except (AttributeError, OSError) as exc:
        report["scheduler"] = f"SCHED_OTHER (SCHED_FIFO refused: {exc})"
    try:
        libc = _libc()
        if libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
            report["mlockall"] = "applied"
        else:
            report["mlockall"] = f"not applied: {os.strerror(ctypes.get_errno())}"
        if libc.prctl(PR_SET_TIMERSLACK, TIMER_SLACK_NS, 0, 0, 0) == 0:
            report["timer_slack_ns"] = TIMER_SLACK_NS
        else:
            report["timer_slack_ns"] = f"not set: {os.strerror(ctypes.get_errno())}"
    except OSError as exc:  # no libc to load (not Linux)
        report["mlockall"] = report["timer_slack_ns"] = f"not available: {exc}"
    if cpus:
        try:
            os.sched_setaffinity(0, set(cpus))
            report["cpu_affinity"] = sorted(os.sched_getaffinity(0))
        except (AttributeError, OSError) as exc:
            report["cpu_affinity"] = f"not set: {exc}"
    else:
        report["cpu_affinity"] = "not set (all CPUs)"
    return report


@contextlib.contextmanager
def paused_gc(collect: bool = True) -> Iterator[None]:
    """The cyclic GC frozen and off inside, restored (and one collection run) after. `collect` False skips
    the collection before the freeze (about 0.12 s after the imports: what a short offline run saves; the
    garbage of the set-up then stays frozen, a few MB)."""
    was_enabled = gc.isenabled()
    if collect:
        gc.collect()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        gc.unfreeze()
        if was_enabled:
            gc.enable()
