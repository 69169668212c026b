"""`local`: a fast in-process CAN bus for the threads mode (a python-can interface plugin, `sbw_local`).

python-can's `virtual` bus deep-copies every frame for every receiver and wakes each receiver through a
`queue.Queue` condition variable: measured here, six nodes exchanging the bench's ten frames per tick on it
top out at about 570 ticks/s with no logic at all (`scripts/bench_bench.py`). This bus hands the *same*
`can.Message` object to every receiver (a `collections.deque` per receiver, a bare lock to wake it), which
reached about 6,500 ticks/s in the same bus-only test. The price: received frames are shared and must be
treated as read-only (every node of this project does; use `virtual` for code that mutates received frames).

Semantics otherwise follow python-can's virtual bus: one channel name = one bus, frames go to every other
bus instance on the channel (and to the sender with `receive_own_messages=True`), in the order sent,
unbounded queues, the sender stamps `timestamp`. `receive_ids` (the frame IDs a node consumes) filters
before the frame is queued, so a node's queue holds only what it consumes (extended-ID frames never pass a
filter). `sbw-hil run --bus local[:CHANNEL]`; python-can users: `interface="sbw_local"`.

Two options decide *when* a receiver is woken; neither changes what it receives or in which order:

- `poll_s` (the bench's recorder): the receiver is never woken by a frame; a `recv` that finds its queue
  empty sleeps `poll_s` and looks again. A receiver of every frame (the recorder: 4 io frames per io
  period at 20 kHz) would otherwise be woken, and contend for the interpreter, for most of them.
- `defer_wake` (the lockstep hosts): frames this bus sends do not wake their blocked receivers at once;
  the woken-to-be receivers queue on the channel, and each time a bus of the channel is about to block in
  `recv` it wakes the first of them (a baton). Threads of one interpreter run Python one at a time: a
  receiver woken at `send` can do nothing before the sender blocks, except wake up once more when it gets
  the interpreter lock. Woken at the sender's block, exactly one thread wakes per block and finds the
  interpreter free. Only for a bus whose owner blocks in `recv` after sending (a host's loop does); its
  shutdown wakes whoever is still queued. Realtime hosts do not use it (a frame must wake at once there).
"""

from __future__ import annotations

import threading
import time
from _thread import allocate_lock
from collections import deque
from collections.abc import Iterable

import can

#: one lock for every channel of the process: the member lists, the receivers' wake states and the queued
#: wake-ups (held for a few bytecodes; the interpreter runs one thread at a time anyway)
_LOCK = threading.Lock()
_CHANNELS: dict[str, _Channel] = {}
#: receivers whose wake-up a `defer_wake` send queued, oldest first: one baton for the whole process, since
#: a frame forwarded from one channel to another (the gateway) must not wait for a block on the other one
_QUEUED_WAKES: deque[LocalBus] = deque()

#: the state of a receiver's wake-up while it waits in `recv` (under `_LOCK`)
_NO_WAKE, _WAKE_QUEUED, _WAKE_GIVEN = 0, 1, 2


class _Channel:
    """The buses of one channel name."""

    __slots__ = ("members", "name")

    def __init__(self, name: str) -> None:
        self.name = name
        self.members: tuple[LocalBus, ...] = ()


def _wake_next(skip: LocalBus | None = None) -> None:
    """Under `_LOCK`: give the first queued wake-up (not `skip`'s own: it is awake) to its receiver."""
    while _QUEUED_WAKES:
        bus = _QUEUED_WAKES.popleft()
        if bus is skip:
            bus._wake_state = _NO_WAKE
            continue
        bus._wake_state = _WAKE_GIVEN
        bus._wake.release()
        return


class LocalBus(can.BusABC):
    def __init__(
        self,
        channel: str = "sbw",
        receive_own_messages: bool = False,
        receive_ids: Iterable[int] | None = None,
        defer_wake: bool = False,
        poll_s: float | None = None,
        **kwargs,
    ) -> None:
        """`defer_wake`, `poll_s`: when a receiver is woken (the module docstring); the defaults wake every
        receiver at every frame, as python-can's virtual bus does."""
        self.channel_info = f"sbw_local channel {channel!r}"
        self._channel_name = str(channel)
        self._own = bool(receive_own_messages)
        self._frames: deque[can.Message] = deque()
        #: standard frame IDs this bus takes (None: every frame); the sender tests it before the append
        self._accepts = frozenset(receive_ids) if receive_ids is not None else None
        self._defer = bool(defer_wake)
        self._poll_s = float(poll_s) if poll_s else None
        #: held while nobody wakes this receiver; a sender (or the baton) releases it to wake it
        self._wake = allocate_lock()
        self._wake.acquire()
        self._waiting = False
        self._wake_state = _NO_WAKE
        self._open = True
        with _LOCK:
            chan = _CHANNELS.get(self._channel_name)
            if chan is None:
                chan = _CHANNELS[self._channel_name] = _Channel(self._channel_name)
            chan.members = (*chan.members, self)
        self._chan = chan
        for key in ("interface", "fd", "rx_queue_size"):
            kwargs.pop(key, None)
        super().__init__(channel=channel, **kwargs)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """python-can's `BusABC.recv`; a frame already queued on a bus without `can_filters` is returned at
        once (measured 0.2 against 1.4 us per frame: its loop, clock reads and receive-logging call)."""
        if self._frames and self._filters is None:
            return self._frames.popleft()
        return super().recv(timeout)

    def _recv_internal(self, timeout: float | None):
        frames = self._frames
        if frames:  # nearly always when a frame is due: no lock, no wait (deque.popleft is atomic)
            return frames.popleft(), False
        if timeout == 0:
            return None, False
        with _LOCK:
            if frames:
                return frames.popleft(), False
            if self._poll_s is None:
                self._waiting = True
            if _QUEUED_WAKES:  # about to block: the baton goes to the first receiver queued for it
                _wake_next(skip=self)
        if self._poll_s is not None:
            time.sleep(self._poll_s if timeout is None else min(self._poll_s, timeout))
        else:
            woken = self._wake.acquire(True, -1 if timeout is None else timeout)
            with _LOCK:
                self._waiting = False
                state = self._wake_state
                if state == _WAKE_GIVEN and not woken:  # released after the timeout: take it back
                    self._wake.acquire(False)
                elif state == _WAKE_QUEUED:
                    _QUEUED_WAKES.remove(self)
                self._wake_state = _NO_WAKE
        if frames:
            return frames.popleft(), False
        return None, False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if not self._open:
            raise can.CanOperationError("bus is shut down")
        msg.timestamp = time.time()
        msg.channel = self._channel_name
        frame_id = None if msg.is_extended_id else msg.arbitration_id
        with _LOCK:
            for member in self._chan.members:
                if (member is not self or self._own) and (
                    member._accepts is None or frame_id in member._accepts
                ):
                    member._frames.append(msg)
                    if member._waiting and member._wake_state == _NO_WAKE:
                        if self._defer:
                            member._wake_state = _WAKE_QUEUED
                            _QUEUED_WAKES.append(member)
                        else:
                            member._wake_state = _WAKE_GIVEN
                            member._wake.release()

    def wake_queued(self) -> None:
        """Wake every receiver whose wake-up is still queued (a `defer_wake` bus whose owner will not block
        in `recv` again, e.g. a host leaving its loop)."""
        with _LOCK:
            while _QUEUED_WAKES:
                _wake_next()

    def shutdown(self) -> None:
        if self._open:
            self._open = False
            chan = self._chan
            with _LOCK:
                chan.members = tuple(m for m in chan.members if m is not self)
                if self._wake_state == _WAKE_QUEUED:
                    _QUEUED_WAKES.remove(self)
                    self._wake_state = _NO_WAKE
                while _QUEUED_WAKES:  # nobody may block after this one: wake every queued receiver
                    _wake_next()
                if not chan.members and _CHANNELS.get(chan.name) is chan:
                    del _CHANNELS[chan.name]
        super().shutdown()
