"""The realtime schedule check in front of the ECU's open-switch detector (emulator.nodes.schedule_guard)."""

from __future__ import annotations

from emulator.nodes.schedule_guard import SETTLE_SAMPLES, ScheduleGuard

PERIOD_S = 1e-3


def _guard(times_s: list[float]) -> ScheduleGuard:
    clock = iter(times_s)
    return ScheduleGuard(PERIOD_S, clock=lambda: next(clock))


def test_samples_on_their_period_are_trusted_jitter_included():
    times = [k * PERIOD_S + (0.3e-3 if k % 2 else 0.0) for k in range(10)]
    # +-0.3 ms of jitter around a 1 ms period: off by at most 0.3 ms of the period, inside the tolerance
    guard = _guard(times)
    assert all(guard.trusted(k) for k in range(10)) and guard.untrusted == 0


def test_a_late_sample_and_the_catch_up_after_it_are_not_trusted():
    # samples 0-4 on time, sample 5 six periods late, then 6-9 in quick succession (a plant catching up),
    # then on schedule again
    times = [k * PERIOD_S for k in range(5)] + [10e-3, 10.1e-3, 10.2e-3, 10.3e-3, 10.4e-3]
    times += [10.4e-3 + n * PERIOD_S for n in range(1, 8)]
    guard = _guard(times)
    trusted = [guard.trusted(k) for k in range(len(times))]
    assert trusted[:5] == [True] * 5
    assert trusted[5:10] == [False] * 5  # late, then bunched
    assert trusted[10 : 10 + SETTLE_SAMPLES - 1] == [False] * (SETTLE_SAMPLES - 1)  # settling
    assert all(trusted[10 + SETTLE_SAMPLES - 1 :])
    assert guard.untrusted == 5 + SETTLE_SAMPLES - 1


def test_a_skipped_sample_index_is_off_schedule_whatever_the_timing():
    guard = _guard([k * PERIOD_S for k in range(6)])
    assert [guard.trusted(k) for k in (0, 1, 3, 4, 5, 6)] == [True, True, False, False, False, True]
