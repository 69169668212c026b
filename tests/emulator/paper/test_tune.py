"""`sbw-hil tune`: SADE and scipy DE on the same budget, a gains file the sade-stsmc loop reads, the figure."""

from __future__ import annotations

import json
from pathlib import Path

from controllers.current_loops.sade_gains import GAINS_FILE, load_sade_gains
from tests.cli import sbw

REPO = Path(__file__).resolve().parents[3]


def test_tune_writes_gains_the_loop_reads(tmp_path):
    gains = tmp_path / "gains.json"
    gains.write_text(GAINS_FILE.read_text())  # start from the shipped file: other entries must survive
    before = json.loads(gains.read_text())["gains"]
    report = tmp_path / "tune"
    proc = sbw(
        "tune",
        "scenarios/paper/e3_fault_early.toml",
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
    read = load_sade_gains(1e-3, "explicit", gains)
    assert read == {"gamma": record["sade"]["gamma"], "beta": record["sade"]["beta"]}
    untouched = [e for e in after if e["discretisation"] == "implicit"]
    assert untouched == [e for e in before if e["discretisation"] == "implicit"]
    assert (report / "convergence.png").stat().st_size > 5000
    assert "scipy DE" in (report / "tune.md").read_text()


def test_tune_bad_scenario_exits_2(tmp_path):
    proc = sbw("tune", str(tmp_path / "missing.toml"))
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
