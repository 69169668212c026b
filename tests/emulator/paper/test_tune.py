"""`sbw-hil tune`: closed loop (offline bench fault runs; tune.json as docs/contracts.md defines it) and
`--open-loop` (SADE and scipy DE on the same budget, a gains file the sade-stsmc loop reads, the figure)."""

from __future__ import annotations

import json
import math
from pathlib import Path

from controllers.current_loops.sade_gains import GAINS_FILE, load_sade_gains
from tests.cli import SINGLE_RATE, sbw

REPO = Path(__file__).resolve().parents[3]


def test_tune_writes_gains_the_loop_reads(tmp_path):
    gains = tmp_path / "gains.json"
    gains.write_text(GAINS_FILE.read_text())  # start from the shipped file: other entries must survive
    before = json.loads(gains.read_text())["gains"]
    report = tmp_path / "tune"
    proc = sbw(
        "tune",
        "scenarios/paper/e3_fault_early.toml",
        "--open-loop",
        "--out",
        str(gains),
        "--report-dir",
        str(report),
        "--pop",
        "10",
        "--generations",
        "8",
        "--quiet",
    )
    assert proc.returncode == 0, proc.stderr
    record = json.loads((report / "tune.json").read_text())
    assert record["sade"]["nfev"] == record["scipy_de"]["nfev"] == record["budget_evaluations"] == 10 * 9
    assert len(record["sade"]["history"]) == 8 and len(record["scipy_de"]["history"]) == 8
    b = record["sade"]["bounds"]
    assert b["gamma_min"] <= record["sade"]["gamma"] <= b["gamma_max"]
    assert b["beta_min"] <= record["sade"]["beta"] <= b["beta_max"]
    # the best J never gets worse from one generation to the next
    assert all(x >= y for x, y in zip(record["sade"]["history"], record["sade"]["history"][1:]))
    after = json.loads(gains.read_text())["gains"]
    assert len(after) == len(before)
    read = load_sade_gains(5e-5, "explicit", gains)  # the 20 kHz default loop's entry
    assert read == {"gamma": record["sade"]["gamma"], "beta": record["sade"]["beta"]}
    untouched = [e for e in after if e["discretisation"] == "implicit"]
    assert untouched == [e for e in before if e["discretisation"] == "implicit"]
    assert (report / "convergence.png").stat().st_size > 5000
    assert "scipy DE" in (report / "tune.md").read_text()
    assert set(record["sade"]["gains"]) == set(record["bounds"]) == {"gamma", "beta"}  # the contract's form
    assert record["scipy_de"]["J"] == record["scipy_de"]["fun"]


def test_closed_loop_tune_writes_the_contract_record(tmp_path, capsys):
    from emulator.cli import main

    report = tmp_path / "tune"
    status = main(
        [
            "tune",
            "scenarios/paper/e3_fault_early.toml",
            "--report-dir",
            str(report),
            "--pop",
            "5",
            "--generations",
            "1",
            "--seeds",
            "1",
            "--held-out-seeds",
            "2",
            "--duration",
            "0.3",
            "--out",
            str(tmp_path / "gains.json"),
            "--quiet",
            *SINGLE_RATE,  # the record's form does not depend on the rate; 1 kHz is 10x faster
        ]
    )
    assert status == 0, capsys.readouterr().err
    record = json.loads((report / "tune.json").read_text())
    bounds = record["bounds"]
    for tuner in ("sade", "scipy_de"):
        entry = record[tuner]
        assert set(entry["gains"]) <= set(bounds) and set(entry["gains"]) == {"gamma", "beta"}
        for name, value in entry["gains"].items():
            assert bounds[name][0] <= value <= bounds[name][1]
        assert entry["J"] is not None and math.isfinite(entry["J"]) and entry["J"] > 0
    assert record["sade"]["nfev"] == record["budget_evaluations"] == 5 * 2
    assert len(record["sade"]["evaluations"]) == 10
    # the best of the SADE run is one of the candidates it evaluated
    assert record["sade"]["J"] == min(e["J"] for e in record["sade"]["evaluations"] if e["J"] is not None)
    inside = all(0.01 <= p <= 0.99 for p in record["sade"]["position_in_box"].values())
    assert record["sade"]["inside_bounds"] == inside
    # the box is derived for this bench's 150 V link, above the 48 V one the stsmc kind's floor comes from
    assert bounds["gamma"][0] > record["untuned"]["gains"]["gamma"]
    cells = {(row["scenario"], row["cell"]) for row in record["tables"]}
    assert ("e3_fault_early", "normal_peak_a") in cells and len(cells) == 4
    assert "SADE-STSMC" in (report / "tune.md").read_text()
    # --out: the tuned gains as an entry the sade-stsmc law reads (1 kHz, explicit)
    assert load_sade_gains(1e-3, "explicit", tmp_path / "gains.json") == record["sade"]["gains"]


def test_closed_loop_tune_refuses_a_scenario_without_a_gate_fault(tmp_path, capsys):
    from emulator.cli import main

    status = main(["tune", "scenarios/demo.toml", "--set", "faults=[]", "--report-dir", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and "no gate_open fault" in err[0]
    # e3's fault at 0.15 s lies beyond a 0.1 s tuning run: no post-fault response to judge
    status = main(
        ["tune", "scenarios/paper/e3_fault_early.toml", "--duration", "0.1", "--report-dir", str(tmp_path)]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and "within --duration 0.1 s" in err[0]


def test_stsmc_gain_keys_reach_the_law(tmp_path, capsys):
    """`[ecu] stsmc_gamma` / `stsmc_beta` change the sade-stsmc run; 0 keeps the kind's own gains."""
    from emulator.cli import main

    traces = {}
    for name, sets in {
        "own": [],
        "zero": ["ecu.stsmc_gamma=0", "ecu.stsmc_beta=0"],
        "set": ["ecu.stsmc_gamma=9000.0", "ecu.stsmc_beta=2e7"],
    }.items():
        out = tmp_path / name
        argv = [
            "offline",
            "scenarios/paper/e3_fault_early.toml",
            "--set",
            "duration_s=0.2",
            "--out",
            str(out),
        ]
        for item in sets:
            argv += ["--set", item]
        assert main([*argv, "--quiet", "--no-figures"]) == 0, capsys.readouterr().err
        traces[name] = (out / "trace.csv").read_bytes()
    assert traces["own"] == traces["zero"] and traces["own"] != traces["set"]
    assert (
        main(["offline", "scenarios/demo.toml", "--set", "ecu.stsmc_beta=-1", "--out", str(tmp_path / "x")])
        == 2
    )
    capsys.readouterr()
    pi_with_gains = ["--set", "controller=pi", "--set", "ecu.stsmc_gamma=9000", "--out", str(tmp_path / "y")]
    assert main(["offline", "scenarios/demo.toml", *pi_with_gains]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "controller = 'pi' has none" in err[0]


def test_tune_bad_scenario_exits_2(tmp_path):
    proc = sbw("tune", str(tmp_path / "missing.toml"))
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
