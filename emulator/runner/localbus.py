"""`local`: a fast in-process CAN bus for the threads mode (a python-can interface plugin, `sbw_local`).

python-can's `virtual` bus deep-copies every frame for every receiver and wakes each receiver through a
`queue.Queue` condition variable: measured here, six nodes exchanging the bench's ten frames per tick on it
top out at about 570 ticks/s with no logic at all (`scripts/bench_bench.py`). This bus hands the *same*
`can.Message` object to every receiver through a `queue.SimpleQueue` (C implementation), which reached
about 6,500 ticks/s in the same bus-only test. The price: received frames are shared and must be treated
as read-only (every node of this project does; use `virtual` for code that mutates received frames).

Semantics otherwise follow python-can's virtual bus: one channel name = one bus, frames go to every other
bus instance on the channel (and to the sender with `receive_own_messages=True`), unbounded queues, the
sender stamps `timestamp`. `receive_ids` (the frame IDs a node consumes) filters before the put, so a
node's queue holds only what it consumes (extended-ID frames never pass a filter). `sbw-hil run --bus local[:CHANNEL]`; python-can users: `interface="sbw_local"`.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Iterable

import can

_CHANNELS: dict[str, list[LocalBus]] = {}
_CHANNELS_LOCK = threading.Lock()


class LocalBus(can.BusABC):
    def __init__(
        self,
        channel: str = "sbw",
        receive_own_messages: bool = False,
        receive_ids: Iterable[int] | None = None,
        **kwargs,
    ) -> None:
        self.channel_info = f"sbw_local channel {channel!r}"
        self._channel = str(channel)
        self._own = bool(receive_own_messages)
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        #: standard frame IDs this bus takes (None: every frame); the sender tests it before the put
        self._accepts = frozenset(receive_ids) if receive_ids is not None else None
        self._open = True
        with _CHANNELS_LOCK:
            _CHANNELS.setdefault(self._channel, []).append(self)
            self._members = _CHANNELS[self._channel]
        kwargs.pop("interface", None)
        kwargs.pop("fd", None)
        kwargs.pop("rx_queue_size", None)
        super().__init__(channel=channel, **kwargs)

    def _recv_internal(self, timeout: float | None):
        try:
            if timeout == 0:
                return self._queue.get_nowait(), False
            return self._queue.get(timeout=timeout), False
        except queue.Empty:
            return None, False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if not self._open:
            raise can.CanOperationError("bus is shut down")
        msg.timestamp = time.time()
        msg.channel = self._channel
        frame_id = None if msg.is_extended_id else msg.arbitration_id
        for member in tuple(self._members):
            if (member is not self or self._own) and (member._accepts is None or frame_id in member._accepts):
                member._queue.put(msg)

    def shutdown(self) -> None:
        if self._open:
            self._open = False
            with _CHANNELS_LOCK:
                self._members.remove(self)
                if not self._members:
                    _CHANNELS.pop(self._channel, None)
        super().shutdown()
