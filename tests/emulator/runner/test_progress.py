"""The progress line of long runs on a non-terminal stderr: nothing for 10 s, then at most every 5 s."""

from __future__ import annotations

import io

from emulator.runner.progress import Progress


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_lines_start_after_10_s_and_come_at_most_every_5_s():
    clock, stream = FakeClock(), io.StringIO()
    progress = Progress(60_000, 1e-3, stream=stream, clock=clock)
    shown = []
    for step in range(0, 400):  # 40 s of wall time in 0.1 s steps, 150 ticks per step
        clock.now = 100.0 + step * 0.1
        progress.update(step * 150)
        if stream.getvalue().count("\n") > len(shown):
            shown.append(round(clock.now - 100.0, 1))
    assert shown == [10.0, 15.0, 20.0, 25.0, 30.0, 35.0]
    first = stream.getvalue().splitlines()[0]
    assert first == "sbw-hil: bench: tick 15000 of 60000 (25 %, 15.000 s simulated) after 10 s"


def test_nothing_when_disabled_or_short():
    clock, stream = FakeClock(), io.StringIO()
    quiet = Progress(100, 1e-3, stream=stream, clock=clock, enabled=False)
    clock.now += 60
    quiet.update(50)
    short = Progress(100, 1e-3, stream=stream, clock=clock)
    clock.now += 9.9
    short.update(100)
    short.close()
    assert stream.getvalue() == "" and not quiet.due()
