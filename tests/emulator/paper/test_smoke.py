"""`sbw-hil paper --smoke` end to end: every table and figure, complete tables, metrics that an
independent reading of the definitions reproduces from each trace."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

from tests.cli import SINGLE_RATE
from tests.emulator.paper.independent_metrics import read_columns, recompute

REPO = Path(__file__).resolve().parents[3]
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper-smoke")
    proc = subprocess.run(
        # single-rate: the report's form does not depend on the loop rate (test_parts checks the rate line)
        [sys.executable, "-m", "emulator", "paper", "--smoke", "--out", str(out), "--quiet", *SINGLE_RATE],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr
    return out


def _tables(text: str) -> list[list[list[str]]]:
    tables, current = [], []
    for line in text.splitlines():
        if line.startswith("|"):
            current.append([c.strip() for c in line.strip().strip("|").split("|")])
        elif current:
            tables.append(current)
            current = []
    if current:
        tables.append(current)
    return tables


def test_report_has_every_table_and_figure(smoke):
    text = (smoke / "report.md").read_text()
    for n in (2, 3, 4, 5):
        assert f"## Table {n} " in text
    for name in (
        "figure6_e1.png",
        "figure7_e2.png",
        "figure8_e3.png",
        "figure9_e4.png",
        "tuning_convergence.png",
    ):
        assert (smoke / name).stat().st_size > 5000, name
        assert f"]({name})" in text
    assert "isolation = detected" in text and "ECU detection latency" in text
    assert "commit: `" in text and "seeds: 1;" in text and "smoke configuration" in text
    assert "bench on bus `virtual`, clock `lockstep`" in text


def test_tables_are_complete(smoke):
    text = (smoke / "report.md").read_text()
    for table in _tables(text):
        width = len(table[0])
        for row in table:
            assert len(row) == width, row
            assert all(cell for cell in row), f"empty cell in {row}"
    # every cell of Tables 2-5 is "ours (paper)": a mean +- std or a stated reason, then the paper's value
    sections = re.split(r"\n## ", text)
    for sec in sections:
        if not re.match(r"Table [2-5] ", sec):
            continue
        first = _tables(sec.split("\n### ")[0])[0]
        for row in first[2:]:
            for cell in row[1:]:
                assert re.fullmatch(
                    r"(-?\d+\.\d+ ± \d+\.\d+|not settled within the run)( \[.*\])? \(-?[\d.]+\)", cell
                ), cell


def test_claims_have_verdicts(smoke):
    text = (smoke / "report.md").read_text()
    verdicts = re.findall(r"^### [A-Z]\d: \*\*(.+?)\*\*", text, flags=re.M)
    assert len(verdicts) >= 8
    assert set(verdicts) <= {"held", "partly", "not held"}


def test_metrics_json_agrees_with_an_independent_recomputation(smoke):
    results = json.loads((smoke / "results.json").read_text())["results"]
    assert len(results) == len({r["run_id"] for r in results}) >= 28
    for res in results:
        run = Path(res["out_dir"])
        scenario = tomllib.loads((run / "scenario.toml").read_text())
        metrics = json.loads((run / "metrics.json").read_text())
        mine = recompute(read_columns(run / "trace.csv"), scenario)
        assert len(mine) == len(metrics["events"])
        for ours, theirs in zip(mine, metrics["events"]):
            assert ours["t0"] == pytest.approx(theirs["t0"])
            for key in ("peak_mismatch", "steady_mismatch"):
                assert ours[key] == pytest.approx(theirs[key], abs=1e-9, rel=1e-9), (run, key)
            for role in ("normal", "faulty"):
                if role in ours:
                    assert ours[role]["peak_irms"] == pytest.approx(theirs[role]["peak_irms"], rel=1e-9)
                    if ours[role]["settling_time"] is None:
                        assert theirs[role]["settling_time"] is None
                    else:
                        assert ours[role]["settling_time"] == pytest.approx(
                            theirs[role]["settling_time"], abs=1e-9
                        )
                    assert ours[role]["surge_irms"] == pytest.approx(
                        theirs[role]["surge_irms"], abs=1e-9, rel=1e-9
                    )
                    if role == "normal":
                        assert ours[role]["chatter_a"] == pytest.approx(
                            theirs[role]["chatter_a"], abs=1e-9, rel=1e-9
                        )


def test_runs_went_through_the_bench_with_the_seed_noise(smoke):
    results = json.loads((smoke / "results.json").read_text())["results"]
    for res in results:
        run = Path(res["out_dir"])
        scenario = tomllib.loads((run / "scenario.toml").read_text())
        assert scenario["sensors"]["current_noise_a"] > 0 and scenario["seed"] == 1
        nodes = {n["name"]: n for n in json.loads((run / "nodes.json").read_text())}
        assert nodes["plant"]["bus"].startswith("virtual:paper-")
        assert (run / "can.log").stat().st_size > 0
    s1 = [r for r in results if r["case"]["group"] == "switch"]
    assert s1 and all(r["detection"]["switches"] == ["S1"] for r in s1)
    main = [r for r in results if r["case"]["group"] == "main" and r["detection"]]
    assert main and all(r["detection"]["switches"] == ["S3"] for r in main)


def _never_settling(results: list[dict], law: str, hz: float) -> list[dict]:
    """A copy of `results` at current loop `hz` in which `law`'s motors never settle after the e3/e4 fault."""
    out = []
    for r in results:
        r = json.loads(json.dumps(r))
        r["current_loop_hz"] = hz
        case = r["case"]
        if case["experiment"] in ("e3", "e4") and (case["group"], case["variant"]) == ("main", law):
            for event in r["metrics"]["events"]:
                if event["kind"] == "fault":
                    event["faulty"]["settling_time"] = event["normal"]["settling_time"] = None
        out.append(r)
    return out


def test_the_sensitivity_table_puts_each_claims_verdict_per_rate_side_by_side(smoke):
    from emulator.paper.claims import build_claims
    from emulator.paper.sensitivity import sensitivity_lines

    results = json.loads((smoke / "results.json").read_text())["results"]
    # A2 (SADE-STSMC settles faster than PI) made to hold in one set and to fail in the other
    fast, slow = _never_settling(results, "sade-stsmc", 20000.0), _never_settling(results, "pi", 1000.0)
    lines = sensitivity_lines([fast, slow])
    assert lines[0] == "## Sensitivity: the claims at 20 kHz and at 1 kHz current loop"
    assert "| claim | 20 kHz | 1 kHz |" in lines and any("single-rate" in ln for ln in lines)
    rows = {ln.split(" | ")[0].strip("| "): [c.strip() for c in ln.strip("|").split("|")[1:]] for ln in lines
            if ln.startswith("| ") and not ln.startswith("| claim")}  # fmt: skip
    for column, claims in enumerate((build_claims(fast), build_claims(slow))):
        for claim in claims:
            won = sum(1 for c in claim.comparisons if c.better and c.distinguishable)
            assert rows[claim.key][column] == f"{claim.verdict} ({won}/{len(claim.comparisons)})"
    assert rows["A2"] == ["not held (0/4)", "held (4/4)"]
    with pytest.raises(ValueError, match="a current-loop rate of its own"):
        sensitivity_lines([results, results])
