"""Logarithmic load transfer (eq. 10): end points, monotonicity, step count, schedule in time."""

import math

import pytest

from controllers.load_transfer import LoadTransfer, log_shares


def test_paper_end_points_and_values():
    assert log_shares(0) == (10.0, 10.0)
    faulty, healthy = log_shares(11)
    assert faulty == pytest.approx(0.0, abs=1e-12) and healthy == pytest.approx(20.0, abs=1e-12)
    # eq. 10 at x = 3: 10 - 10 ln 4 / ln 12
    assert log_shares(3)[0] == pytest.approx(10 - 10 * math.log(4) / math.log(12), abs=1e-12)
    for step in range(12):
        f, h = log_shares(step)
        assert f + h == pytest.approx(20.0, abs=1e-12)


@pytest.mark.parametrize("n,total", [(11, 20.0), (5, 40.0), (15, 7.5), (1, 3.0)])
def test_monotone_and_concave_for_any_n_and_total(n, total):
    values = [log_shares(s, n, total) for s in range(n + 1)]
    assert values[0] == pytest.approx((total / 2, total / 2))
    assert values[-1][0] == pytest.approx(0.0, abs=1e-12)
    for (f0, h0), (f1, h1) in zip(values, values[1:]):
        assert f1 < f0 and h1 > h0
    drops = [a[0] - b[0] for a, b in zip(values, values[1:])]
    assert all(d1 <= d0 + 1e-12 for d0, d1 in zip(drops, drops[1:]))  # log curve: largest drop first


def test_bad_steps_rejected():
    for bad in (-1, 12):
        with pytest.raises(ValueError):
            log_shares(bad)
    with pytest.raises(ValueError):
        log_shares(0, n=0)


def test_schedule_in_time_matches_paper_timing():
    # fault at 0.2 s, transfer done by 0.25 s, 11 steps (paper's Table 5 case)
    lt = LoadTransfer(start_s=0.2, duration_s=0.05, n_steps=11)
    assert lt.at(0.1) == (0, 0.5, 0.5)
    ticks = [k * 1e-3 for k in range(150, 300)]
    steps = [lt.step_at(t) for t in ticks]
    assert steps == sorted(steps)
    assert set(steps) == set(range(12))  # every step 0..11 is visited at a 1 ms tick
    assert lt.step_at(0.25) == 11 and lt.step_at(0.2499) == 10 and lt.done(0.25)
    for t in ticks:
        step, faulty, healthy = lt.at(t)
        ref_f, ref_h = log_shares(step, 11, 20.0)
        assert 20.0 * faulty == pytest.approx(ref_f, abs=1e-12)
        assert 20.0 * healthy == pytest.approx(ref_h, abs=1e-12)


def test_schedule_from_other_initial_share():
    lt = LoadTransfer(start_s=0.0, duration_s=0.1, n_steps=4, initial_faulty_share=0.3)
    assert lt.at(0.0)[1] == pytest.approx(0.3)
    assert lt.at(1.0) == (4, 0.0, 1.0)
    with pytest.raises(ValueError):
        LoadTransfer(start_s=0.0, duration_s=0.0)
