"""Helpers of the scripts that run a campaign and turn its results into a docs/results.md section
(scripts/fit_e1_asymmetry.py, scripts/make_surge_table.py): write and run a campaign file, read its rows
and run traces, mean and sample standard deviation over seeds, replace a marked section of a document."""

from __future__ import annotations

import csv
import statistics
import subprocess
import sys
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def git_commit() -> str:
    """The commit the numbers come from (with '+changes' when the work tree differs from it)."""
    head = subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True
    ).stdout.strip()
    dirty = subprocess.run(["git", "status", "--porcelain"], cwd=REPO, capture_output=True, text=True).stdout
    return head + (" (+uncommitted changes)" if dirty.strip() else "")


def resolved_current_loop_hz(scenario: Path, asked_hz: float) -> float:
    """The current-loop rate the runs of ``scenario`` use: ``asked_hz``, or (0) the scenario's own, resolved
    as the bench resolves it (the PWM rate by default): the rate a section is labelled with."""
    from emulator import scenario as scenario_mod

    overrides = [f"ecu.current_loop_hz={asked_hz:g}"] if asked_hz else []
    return scenario_mod.load(scenario, overrides).ecu.current_loop_hz


def run_campaign(
    campaign: dict[str, Any], out_dir: Path, workers: int, *, allow_failed: bool = False
) -> list[dict[str, str]]:
    """Write ``campaign`` (a campaign file's content) to out_dir.toml, run it with `sbw-hil campaign` into
    out_dir (resumed: runs already there are not repeated) and return the rows of its results.csv; a
    failed run ends the script unless ``allow_failed`` (then its row has status "failed" and a reason)."""
    import tomli_w

    from emulator import cli

    out_dir.parent.mkdir(parents=True, exist_ok=True)
    path = out_dir.with_suffix(".toml")
    path.write_text(tomli_w.dumps(campaign), encoding="utf-8")
    status = cli.main(["campaign", str(path), "--out", str(out_dir), "--workers", str(workers), "--quiet"])
    if status != 0 and not (allow_failed and (out_dir / "results.csv").exists()):
        raise SystemExit(f"campaign {path} ended with status {status}")
    with (out_dir / "results.csv").open(newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    failed = [r for r in rows if r["status"] != "done"]
    if failed and not allow_failed:
        raise SystemExit(
            f"{len(failed)} run(s) of {path} failed, e.g. {failed[0]['run_id']}: {failed[0]['reason']}"
        )
    return rows


def number(row: dict[str, str], key: str) -> float | None:
    text = row.get(key, "")
    return float(text) if text not in ("", None) else None


def mean_sd(values: list[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (0 for one value)."""
    return statistics.fmean(values), statistics.stdev(values) if len(values) > 1 else 0.0


def fmt(values: list[float], digits: int = 2) -> str:
    """'mean ± sd' of values ('mean' of one value), or 'n/a' when there are none."""
    if not values:
        return "n/a"
    m, s = mean_sd(values)
    return f"{m:.{digits}f} ± {s:.{digits}f}" if len(values) > 1 else f"{m:.{digits}f}"


def replace_section(doc: Path, begin: str, end: str, text: str) -> None:
    """Put ``text`` (which starts with ``begin`` and ends with ``end``) in place of the marked section of
    ``doc``, or append it when there is none; the rest of the file stays as it is."""
    body = doc.read_text(encoding="utf-8")
    if begin in body and end in body:
        body = body[: body.index(begin)] + text + body[body.index(end) + len(end) :]
    else:
        body = body.rstrip("\n") + "\n\n" + text + "\n"
    doc.write_text(body, encoding="utf-8")


def publish(result: dict[str, Any], json_path: Path, text: str, section: str | None) -> None:
    """Write ``result`` as JSON to json_path, print the section ``text`` and, unless ``section`` is None,
    put it into docs/results.md in place of that section at the result's current-loop rate."""
    import json

    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(result, indent=1), encoding="utf-8")
    print(text)
    if section is not None:
        replace_section(REPO / "docs" / "results.md", *markers(section, result["current_loop_hz"]), text)


def command_line(script: str, argv: list[str]) -> str:
    """How the script was called, for the section's "command" line."""
    return " ".join(["python", f"scripts/{Path(script).name}", *argv])


def markers(name: str, current_loop_hz: float) -> tuple[str, str]:
    """The begin / end markers of a script's docs/results.md section at one current-loop rate."""
    return f"<!-- {name}-{current_loop_hz:g}hz:begin -->", f"<!-- {name}-{current_loop_hz:g}hz:end -->"
