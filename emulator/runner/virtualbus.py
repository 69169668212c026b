"""python-can's `virtual` bus with receive filters applied *before* the per-receiver deep copy.

python-can's `VirtualBus.send` deep-copies every frame into the queue of every other bus on the channel
(about 7.5 us per copy here) and a receiver's `can_filters` are applied only later, in its `recv`. A bench
node consumes two to six of the bench's eleven messages, so most of those copies are thrown away. This bus
registers its accepted frame IDs with its queue; `send` (of any `FilteredVirtualBus` on the channel) copies a
frame only into the queues that accept it. A plain python-can `VirtualBus` on the same channel (a user's
own node) has no registration and keeps receiving everything, and its own sends reach everyone as before.
"""

from __future__ import annotations

import queue
import time
from collections.abc import Iterable
from copy import deepcopy
from weakref import WeakKeyDictionary

import can
from can.interfaces.virtual import VirtualBus

#: queue of a filtered bus -> the standard frame IDs it accepts (queues of unfiltered buses are absent)
_ACCEPTS: WeakKeyDictionary[queue.Queue, frozenset[int]] = WeakKeyDictionary()


class FilteredVirtualBus(VirtualBus):
    def __init__(self, channel=None, *, receive_ids: Iterable[int] | None = None, **kwargs) -> None:
        super().__init__(channel, **kwargs)
        if receive_ids is not None:
            _ACCEPTS[self.queue] = frozenset(receive_ids)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """python-can 4.6's `VirtualBus.send`, with the receiver's filter tested before the copy."""
        self._check_if_open()
        timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        frame_id = None if msg.is_extended_id else msg.arbitration_id
        all_sent = True
        for bus_queue in self.channel:
            if bus_queue is self.queue and not self.receive_own_messages:
                continue
            accepts = _ACCEPTS.get(bus_queue)
            if accepts is not None and frame_id not in accepts:
                continue
            msg_copy = deepcopy(msg)
            msg_copy.timestamp = timestamp
            msg_copy.channel = self.channel_id
            msg_copy.is_rx = bus_queue is not self.queue
            try:
                bus_queue.put(msg_copy, block=True, timeout=timeout)
            except queue.Full:
                all_sent = False
        if not all_sent:
            raise can.CanOperationError("Could not send message to one or more recipients")
