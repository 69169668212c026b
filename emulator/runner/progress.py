"""Progress of a run, in ticks: a tqdm bar on a terminal, plain lines on anything else.

On a terminal the bar updates continuously. On a non-terminal stderr (a log file, CI) nothing is printed
for the first `QUIET_S` seconds of wall time, then one line at most every `EVERY_S` seconds, so a long run
shows it is alive without flooding a log.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

QUIET_S = 10.0
EVERY_S = 5.0


class Progress:
    def __init__(
        self,
        total_ticks: int,
        tick_s: float,
        *,
        enabled: bool = True,
        label: str = "bench",
        stream: TextIO | None = None,
        clock=time.monotonic,
    ) -> None:
        self.total = total_ticks
        self.tick_s = tick_s
        self.stream = stream if stream is not None else sys.stderr
        self.label = label
        self.clock = clock
        self.started = clock()
        self.next_line = self.started + QUIET_S
        self.lines = 0
        self._bar = None
        self._shown = 0
        self.enabled = enabled
        if enabled and _is_terminal(self.stream):
            from tqdm import tqdm

            self._bar = tqdm(total=total_ticks, unit="tick", desc=label, leave=False, file=self.stream)

    def due(self) -> bool:
        """Whether an update would show anything now (lets a caller skip computing an expensive count)."""
        return self.enabled and (self._bar is not None or self.clock() >= self.next_line)

    def update(self, ticks_done: int) -> None:
        if not self.enabled:
            return
        done = max(0, min(self.total, int(ticks_done)))
        if self._bar is not None:
            if done > self._shown:
                self._bar.update(done - self._shown)
                self._shown = done
            return
        now = self.clock()
        if now < self.next_line:
            return
        elapsed = now - self.started
        share = 100.0 * done / self.total if self.total else 100.0
        self.stream.write(
            f"sbw-hil: {self.label}: tick {done} of {self.total} ({share:.0f} %, "
            f"{done * self.tick_s:.3f} s simulated) after {elapsed:.0f} s\n"
        )
        self.stream.flush()
        self.lines += 1
        self.next_line = now + EVERY_S

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def _is_terminal(stream: TextIO) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False
