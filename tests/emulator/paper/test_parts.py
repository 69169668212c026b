"""The pieces of `sbw-hil paper`: seeds, scenario building, statistics, the claim arithmetic, bad input."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from emulator.campaign.seeding import SPREAD
from emulator.paper.claims import Comparison
from emulator.paper.experiments import EXPERIMENTS, PAPER_SYNC, Case, cases
from emulator.paper.runs import build_scenario
from emulator.paper.tables import Stat, cell
from tests.cli import sbw

REPO = Path(__file__).resolve().parents[3]


def test_stat_mean_std_and_nulls():
    s = Stat.of([1.0, 2.0, 3.0, None])
    assert s.mean == pytest.approx(2.0) and s.std == pytest.approx(1.0) and (s.n, s.n_null) == (3, 1)
    assert "1/4 seeds not settled" in s.text()
    assert Stat.of([None, None]).text().startswith("not settled within the run")
    assert cell(Stat.of([0.5]), 1.85) == "0.50 ± 0.00 (1.85)"


def test_reduction_is_the_papers_arithmetic():
    # the paper's own percentages from its Table 3: 48 % (peak at 0.1 s) and 78.6 % (steady after 0.5 s)
    p = PAPER_SYNC["e2"]
    peak = Comparison("x", p["fuzzy-pid"][0], p["none"][0], Stat.of([1.0]), Stat.of([2.0]))
    steady = Comparison("x", p["fuzzy-pid"][3], p["none"][3], Stat.of([1.0]), Stat.of([1.0]))
    assert peak.paper_reduction == pytest.approx(48.0)
    assert steady.paper_reduction == pytest.approx(78.57, abs=0.01)
    assert peak.ours_reduction == pytest.approx(50.0) and peak.better and peak.distinguishable
    assert steady.ours_reduction == pytest.approx(0.0) and not steady.better
    never = Comparison("x", 0.5, 1.4, Stat.of([None]), Stat.of([0.3]))
    assert never.ours_reduction == -math.inf and not never.better


def test_seeds_change_noise_and_spread_within_the_stated_bound():
    case = Case("e2", "main", "none", ('coupling="none"',))
    a, b, a2 = (build_scenario(case, s).data for s in (1, 2, 1))
    assert a == a2 and a != b
    for data in (a, b):
        assert data["sensors"]["current_noise_a"] > 0
        # e2's motor 1 keeps the paper's 0.75 mismatch, the spread comes on top
        assert abs(data["motor1"]["R"] / (0.75 * 0.958) - 1) <= SPREAD + 1e-12
        assert abs(data["motor2"]["J"] / 1.0e-3 - 1) <= SPREAD + 1e-12
        assert data["coupling"] == "none"


def test_switch_case_and_smoke_duration():
    case = next(c for c in cases() if c.experiment == "e4" and c.group == "switch")
    data = build_scenario(case, 1, EXPERIMENTS["e4"].smoke_duration_s).data
    assert data["faults"][0]["switches"] == ["S1"] and data["duration_s"] == pytest.approx(0.45)
    main = build_scenario(Case("e4", "main", "pi", ('controller="pi"',)), 1).data
    assert main["faults"][0]["switches"] == ["S3"] and main["controller"] == "pi"


def test_every_table_variant_is_a_case():
    ids = {c.case_id for c in cases()}
    for e in ("e1", "e2"):
        assert {f"{e}-main-{c}" for c in ("none", "pid", "fuzzy-pid")} <= ids
    for e in ("e3", "e4"):
        for g in ("main", "detected"):
            assert {f"{e}-{g}-{c}" for c in ("pi", "stsmc", "hinf", "sade-stsmc")} <= ids


@pytest.mark.parametrize("argv", [["--seeds", "0"], ["--bus", "nosuchbus:x"], ["--jobs", "0"]])
def test_bad_arguments_exit_2_with_one_line(argv, tmp_path):
    proc = sbw("paper", "--out", str(tmp_path), *argv)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def test_paper_set_overrides_every_run_before_its_case():
    from emulator.campaign import spec
    from emulator.errors import UsageError
    from emulator.paper.report import _rate_text
    from emulator.paper.runs import BenchChoice, paper_campaign

    choice = BenchChoice(mode="offline", bus=None, overrides=("ecu.current_loop_hz=20000", 'controller="pi"'))
    runs = spec.expand(paper_campaign(cases(), [1], choice, smoke=True))
    e3 = [r for r in runs if r.scenario.name == "e3_fault_early"]
    assert {r.scenario.ecu.current_loop_hz for r in runs} == {20000.0}
    assert {r.scenario.controller for r in e3} == {"pi", "stsmc", "hinf", "sade-stsmc"}  # the case wins
    assert "--set ecu.current_loop_hz=20000" in choice.describe()
    with pytest.raises(UsageError):
        BenchChoice(overrides=("no-equals-sign",)).settings()
    two_rate = [{"current_loop_hz": 20000.0, "tick_s": 1e-3}]
    assert _rate_text(two_rate) == "**current loop 20 kHz**, CAN tick 1 ms"
    assert "single-rate" in _rate_text([{"current_loop_hz": 1000.0, "tick_s": 1e-3}])
