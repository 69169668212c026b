"""CAMPAIGN.toml: loading errors, grid expansion, run ids, and the campaigns/ folder."""

from __future__ import annotations

from pathlib import Path

import pytest

from emulator.campaign import spec
from emulator.campaign.identity import run_id_of
from emulator.errors import UsageError
from tests.emulator.campaign.conftest import REPO, write_campaign


def test_expansion_is_the_product_with_seeds_and_reaches_into_faults(tmp_path):
    path = write_campaign(
        tmp_path / "c.toml",
        'controller = ["pi", "hinf"]\nfaults.0.switch = ["S1", "S2", "S6"]\nfaults.0.t = [0.12, 0.2]',
        seeds="[1, 2]",
    )
    camp = spec.load(path)
    assert camp.grid_keys == ["controller", "faults.0.switch", "faults.0.t"]  # unquoted TOML dotted keys too
    runs = spec.expand(camp)
    assert len(runs) == 2 * 3 * 2 * 2 and len({r.run_id for r in runs}) == len(runs)
    first = runs[0].scenario.data
    assert (
        first["controller"] == "pi"
        and first["faults"][0]["switches"] == ["S1"]
        and first["faults"][0]["t"] == 0.12
    )
    assert first["duration_s"] == 0.3 and first["seed"] == 1 and runs[1].seed == 2
    assert runs[0].point == {"controller": "pi", "faults.0.switch": "S1", "faults.0.t": 0.12}


def test_run_id_is_a_hash_of_the_resolved_scenario(tmp_path):
    runs = spec.expand(spec.load(write_campaign(tmp_path / "c.toml", 'controller = ["pi"]')))
    again = spec.expand(
        spec.load(write_campaign(tmp_path / "d.toml", 'controller = ["pi"]\ncoupling = ["fuzzy-pid"]'))
    )
    # the base scenario's coupling is fuzzy-pid: the same resolved scenario, the same id
    assert runs[0].run_id == again[0].run_id == run_id_of(runs[0].scenario.data)
    other = spec.expand(
        spec.load(write_campaign(tmp_path / "e.toml", 'controller = ["pi"]', duration_s=0.31))
    )
    assert other[0].run_id != runs[0].run_id


@pytest.mark.parametrize(
    "text, message",
    [
        ('base = "scenarios/paper/e3_fault_early.toml"\nmode = "fast"', "mode = 'fast' is not allowed"),
        ('base = "nosuch.toml"', "base scenario 'nosuch.toml' not found"),
        ("seeds = [1]", "needs 'base'"),
        ('base = "scenarios/paper/e3_fault_early.toml"\ncolour = 1', "unknown key 'colour'"),
        ('base = "scenarios/paper/e3_fault_early.toml"\nseeds = [1, 1]', "repeated"),
        ('base = "scenarios/paper/e3_fault_early.toml"\n[grid]\ncontroller = "pi"', "non-empty list"),
        (
            'base = "scenarios/paper/e3_fault_early.toml"\n[grid]\ncontroller = ["pi", "fuzzy"]',
            "controller = 'fuzzy'",
        ),
        ('base = "scenarios/paper/e3_fault_early.toml"\n[grid]\n"faults.3.t" = [0.1]', "index 3 is outside"),
        (
            'base = "scenarios/paper/e3_fault_early.toml"\n[grid]\ncoupling = ["pid", "pid"]',
            "give the same scenario",
        ),
        ("base = [", "not valid TOML"),
    ],
)
def test_mistakes_are_one_clear_error(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text + "\n", encoding="utf-8")
    with pytest.raises(UsageError, match=message) as err:
        spec.expand(spec.load(path))
    assert "\n" not in str(err.value) and str(path) in str(err.value)


def test_the_fault_time_sweep_is_switches_x_20_times_x_4_laws():
    camp = spec.load(REPO / "campaigns" / "fault_time_sweep.toml")
    runs = spec.expand(camp)
    assert len(runs) == 6 * 20 * 4
    assert {r.point["faults.0.switch"] for r in runs} == {f"S{i}" for i in range(1, 7)}
    assert len({r.point["faults.0.t"] for r in runs}) == 20
    assert {r.point["controller"] for r in runs} == {"pi", "stsmc", "hinf", "sade-stsmc"}
    assert camp.seeds == (1,) and camp.mode == "offline"
    data = runs[0].scenario.data
    assert max(r.point["faults.0.t"] for r in runs) < data["duration_s"]


def test_the_detection_campaign_detects():
    runs = spec.expand(spec.load(REPO / "campaigns" / "detection.toml"))
    assert all(r.scenario.data["isolation"] == "detected" for r in runs)
    assert len({r.point["faults.0.switch"] for r in runs}) == 6
    assert len({r.scenario.data["controller"] for r in runs}) == 4 and len({r.seed for r in runs}) >= 3


def test_campaigns_paper_toml_is_the_paper_set():
    from emulator.paper.experiments import cases
    from emulator.paper.runs import BenchChoice, paper_campaign

    from_file = spec.expand(spec.load(REPO / "campaigns" / "paper.toml"))
    in_code = spec.expand(paper_campaign(cases(), [1, 2, 3, 4, 5], BenchChoice(), smoke=False))
    assert len(from_file) == len(in_code) == 140
    assert {r.run_id for r in from_file} == {r.run_id for r in in_code}


def test_every_campaign_in_the_folder_loads():
    files = sorted((REPO / "campaigns").glob("*.toml"))
    assert {f.name for f in files} >= {"paper.toml", "detection.toml", "fault_time_sweep.toml"}
    for path in files:
        assert spec.expand(spec.load(Path(path)))


def test_a_campaign_built_in_code_round_trips_through_its_toml(tmp_path):
    from emulator.paper.experiments import cases
    from emulator.paper.runs import BenchChoice, paper_campaign

    for choice in (BenchChoice(), BenchChoice(clock="realtime"), BenchChoice(mode="offline", bus=None)):
        camp = paper_campaign(cases()[:6], [1, 2], choice, smoke=True)
        path = tmp_path / "c.toml"
        path.write_text(camp.to_toml(), encoding="utf-8")
        again = spec.load(path)
        assert [r.run_id for r in spec.expand(again)] == [r.run_id for r in spec.expand(camp)]
        assert again.one_at_a_time == camp.one_at_a_time == (choice.clock == "realtime")
