"""The claims' verdicts at more than one current-loop rate: the sensitivity table of docs/results.md.

Each result set is a whole `sbw-hil paper` run (every case, every seed) at one `ecu.current_loop_hz`; the
claims of :mod:`emulator.paper.claims` are recomputed from each, and the table puts their verdicts (and how
many of their comparisons are better beyond the seed spread) side by side, so a reader sees which verdict
is a property of the law and which one of the loop rate.
"""

from __future__ import annotations

from emulator.paper.claims import Claim, build_claims


def rate_label(results: list[dict]) -> str:
    """`20 kHz` (the current-loop rate of a result set; `1 kHz + 20 kHz` if it mixes rates)."""
    rates = sorted({r.get("current_loop_hz") for r in results if r.get("current_loop_hz")})
    return " + ".join(f"{hz / 1e3:g} kHz" for hz in rates) or "rate not recorded"


def _cell(claim: Claim) -> str:
    won = sum(1 for c in claim.comparisons if c.better and c.distinguishable)
    return f"{claim.verdict} ({won}/{len(claim.comparisons)})" if claim.comparisons else claim.verdict


def sensitivity_lines(result_sets: list[list[dict]]) -> list[str]:
    """A markdown section: one row per claim, one column per result set (its rate), the verdict and
    `won/compared` (comparisons better beyond the seed spread / comparisons); the first set is the
    default rate."""
    labels = [rate_label(results) for results in result_sets]
    claims_by_set = [build_claims(results) for results in result_sets]
    keys = [c.key for c in claims_by_set[0]]
    lines = [
        "## Sensitivity: the claims at the default current-loop rate and at 1 kHz",
        "",
        f"Every case and seed run again with only `ecu.current_loop_hz` changed ({', '.join(labels)}); "
        "the verdicts as in the claims above, with (comparisons better beyond the seed spread / comparisons). "
        "A verdict that changes with the rate is a property of the loop rate, not of the law.",
        "",
        "| claim | " + " | ".join(labels) + " |",
        "|---|" + "---|" * len(labels),
    ]
    for key in keys:
        cells = []
        for claims in claims_by_set:
            claim = next((c for c in claims if c.key == key), None)
            cells.append(_cell(claim) if claim is not None else "not run")
        lines.append(f"| {key} | " + " | ".join(cells) + " |")
    return lines + [""]
