"""The claims' verdicts at more than one current-loop rate: the sensitivity table of docs/results.md.

Each result set is a whole `sbw-hil paper` run (every case, every seed) at one `ecu.current_loop_hz`; the
claims of :mod:`emulator.paper.claims` are recomputed from each, and the table puts their verdicts (and how
many of their comparisons are better beyond the seed spread) side by side, so a reader sees which verdict
is a property of the law and which one of the loop rate.
"""

from __future__ import annotations

from emulator.paper.claims import Claim, build_claims
from emulator.paper.reasons import is_single_rate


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
    default rate. Each set must hold one rate, and no two sets the same one."""
    labels = [rate_label(results) for results in result_sets]
    if any(" + " in label for label in labels) or len(set(labels)) != len(labels):
        raise ValueError(f"each result set needs a current-loop rate of its own, got {labels}")
    claims_by_set = [build_claims(results) for results in result_sets]
    keys = [c.key for c in claims_by_set[0]]
    single = [label for label, results in zip(labels, result_sets) if is_single_rate(results)]
    lines = [
        f"## Sensitivity: the claims at {' and at '.join(labels)} current loop",
        "",
        f"Every case and seed run again with only `ecu.current_loop_hz` changed ({', '.join(labels)}); "
        "the verdicts as in the claims above, with (comparisons better beyond the seed spread / comparisons).",
    ]
    if single:
        lines.append(
            f"At {', '.join(single)} the bench is the single-rate one (current loop at the CAN rate), whose "
            "supervisor also measures the motor angle from the rack position rather than the motor encoder: "
            "a verdict that changes between the columns changes with both, not with the sample rate alone "
            "(the sample rate alone: docs/results.md, 'Current-loop rate')."
        )
    lines += ["", "| claim | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    for key in keys:
        cells = []
        for claims in claims_by_set:
            claim = next((c for c in claims if c.key == key), None)
            cells.append(_cell(claim) if claim is not None else "not run")
        lines.append(f"| {key} | " + " | ".join(cells) + " |")
    return lines + [""]
