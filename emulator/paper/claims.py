"""The paper's percentage claims (abstract, section 5, conclusions) recomputed from our numbers.

A claim is a set of comparisons "proposed vs baseline" of one quantity (smaller is better: |mismatch|,
settling time, peak RMS current, chattering). For each comparison:

    reduction = (|baseline| - |proposed|) / |baseline| * 100 %      (the paper's own arithmetic)

computed from the paper's table values and from our seed means. A comparison is *better* if our reduction
is > 0, and *distinguishable* if the difference of the means exceeds the combined seed spread
sqrt(std_a^2 + std_b^2). A settling time that is null (not settled) counts as infinitely long.
Verdict: **held** if every comparison is better and distinguishable, **partly** if at least one is,
**not held** if none is (a "better" inside the seed spread is no evidence). The physical reasons are written per claim and verdict in :func:`emulator.paper.reasons.reasons_for`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from emulator.paper.experiments import CONTROLLER_LABELS, PAPER_FAULT, PAPER_SYNC
from emulator.paper.tables import SYNC_COLUMNS, Stat, fault_stats, select, sync_stats
from emulator.protocol.bench import other_motor


@dataclass(frozen=True)
class Comparison:
    label: str
    paper_proposed: float | None
    paper_baseline: float | None
    ours_proposed: Stat
    ours_baseline: Stat

    @staticmethod
    def _reduction(a: float | None, b: float | None) -> float | None:
        if a is None and b is None:
            return None
        if b is None:  # baseline never settles, proposed does
            return 100.0
        if a is None:
            return -math.inf
        if b == 0:
            return None
        return (abs(b) - abs(a)) / abs(b) * 100.0

    @property
    def paper_reduction(self) -> float | None:
        return self._reduction(self.paper_proposed, self.paper_baseline)

    @property
    def ours_reduction(self) -> float | None:
        return self._reduction(self.ours_proposed.mean, self.ours_baseline.mean)

    @property
    def better(self) -> bool:
        r = self.ours_reduction
        return r is not None and r > 0

    @property
    def distinguishable(self) -> bool:
        a, b = self.ours_proposed, self.ours_baseline
        if a.mean is None or b.mean is None:
            return a.mean is not None  # baseline never settles: clearly distinct
        return abs(abs(b.mean) - abs(a.mean)) > math.hypot(a.std or 0.0, b.std or 0.0)


@dataclass
class Claim:
    key: str
    text: str  # the paper's words (abridged)
    comparisons: list[Comparison] = field(default_factory=list)

    @property
    def verdict(self) -> str:
        if not self.comparisons:
            return "not tested"
        if all(c.better and c.distinguishable for c in self.comparisons):
            return "held"
        if any(c.better and c.distinguishable for c in self.comparisons):
            return "partly"
        return "not held"


def _pct(x: float | None) -> str:
    if x is None:
        return "n/a"
    if x == -math.inf:
        return "worse (proposed never settles)"
    return f"{x:+.1f} %"


def _sync_comparisons(results, experiment: str, proposed: str, baseline: str, columns) -> list[Comparison]:
    stats = sync_stats(results, experiment)
    out = []
    for i in columns:
        out.append(
            Comparison(
                f"{experiment} {SYNC_COLUMNS[i]} ({'0.1' if i < 2 else '0.5'} s step): "
                f"{proposed} vs {baseline}",
                PAPER_SYNC[experiment][proposed][i],
                PAPER_SYNC[experiment][baseline][i],
                stats[proposed][i],
                stats[baseline][i],
            )
        )
    return out


def _fault_comparisons(
    results, experiments, roles, metric: str, baseline: str, group: str = "main", proposed: str = "sade-stsmc"
) -> list[Comparison]:
    out = []
    for exp in experiments:
        stats = fault_stats(results, exp, group)
        for role in roles:
            paper = PAPER_FAULT[exp][(role, metric)]
            out.append(
                Comparison(
                    f"{exp} {role} motor {metric.replace('_', ' ')}: {CONTROLLER_LABELS[proposed]} vs "
                    f"{CONTROLLER_LABELS[baseline]}",
                    paper[proposed],
                    paper[baseline],
                    stats[(role, metric)][proposed],
                    stats[(role, metric)][baseline],
                )
            )
    return out


def _chatter_comparisons(results, experiments, baseline: str) -> list[Comparison]:
    out = []
    for exp in experiments:

        def stat(variant, exp=exp):
            runs = select(results, exp, "main", variant)
            # the healthy motor is the one without the gate fault
            return Stat.of(r["extras"][f"chatter_m{other_motor(r['detection']['motor'])}_a"] for r in runs)

        out.append(
            Comparison(
                f"{exp} healthy-motor chattering (RMS tick-to-tick iq change, last 0.5 s): "
                f"SADE-STSMC vs {CONTROLLER_LABELS[baseline]}",
                None,
                None,
                stat("sade-stsmc"),
                stat(baseline),
            )
        )
    return out


def build_claims(results: list[dict]) -> list[Claim]:
    have = {r["case"]["experiment"] for r in results}
    sync = [e for e in ("e1", "e2") if e in have]
    fault = [e for e in ("e3", "e4") if e in have]
    claims: list[Claim] = []
    c = Claim(
        "A1",
        "Abstract: relative to a non-synchronised baseline, the strategy reduces the inter-motor "
        "current mismatch by 8.1-78.6 % across operating conditions (fuzzy-PID vs none, Tables 2-3)",
    )
    for e in sync:
        c.comparisons += _sync_comparisons(results, e, "fuzzy-pid", "none", range(4))
    claims.append(c)
    c = Claim(
        "C1",
        "Conclusions: under the angle step the peak RMS difference falls by 8.1-23.9 % and the "
        "steady-state difference by 66 % (fuzzy-PID vs none, Table 2)",
    )
    if "e1" in have:
        c.comparisons += _sync_comparisons(results, "e1", "fuzzy-pid", "none", range(4))
    claims.append(c)
    c = Claim(
        "C2",
        "Section 5.1 / conclusions: in the double lane change fuzzy-PID lowers the peak by "
        "27.8-51.4 % and the steady state by 53.8-78.6 % against PID and no synchronisation (Table 3)",
    )
    if "e2" in have:
        for base in ("none", "pid"):
            c.comparisons += _sync_comparisons(results, "e2", "fuzzy-pid", base, range(4))
    claims.append(c)
    c = Claim("S1", "Section 5.1: fuzzy-PID beats conventional PID coupling in every cell (Tables 2-3)")
    for e in sync:
        c.comparisons += _sync_comparisons(results, e, "fuzzy-pid", "pid", range(4))
    claims.append(c)
    for key, base, paper_range in (
        ("A2", "pi", "50-70 %"),
        ("A3", "stsmc", "9-20 %"),
        ("A4", "hinf", "16.7 %"),
    ):
        c = Claim(
            key,
            f"Abstract: after the fault SADE-STSMC shortens the stabilisation (settling) time by "
            f"{paper_range} against {CONTROLLER_LABELS[base]} (Tables 4-5, both motors)",
        )
        c.comparisons += _fault_comparisons(results, fault, ("normal", "faulty"), "settling_time", base)
        claims.append(c)
    c = Claim(
        "C3",
        "Conclusions: against PI the peak current falls by 37.5 % (early fault) and 70.5 % (late "
        "fault, faulty motor), against STSMC by 24.2 %, against H-inf the faulty motor's peak by "
        "42.7 % (Tables 4-5)",
    )
    for base in ("pi", "stsmc", "hinf"):
        c.comparisons += _fault_comparisons(results, fault, ("normal", "faulty"), "peak_irms", base)
    claims.append(c)
    c = Claim(
        "C4",
        "Sections 5.2 / conclusions: SADE-STSMC eliminates the chattering that STSMC still shows "
        "(our measure: RMS of the tick-to-tick change of the healthy motor's iq in the last 0.5 s)",
    )
    for base in ("stsmc", "hinf", "pi"):
        c.comparisons += _chatter_comparisons(results, fault, base)
    claims.append(c)
    return claims


def claim_lines(claims: list[Claim], reasons: dict[str, Callable[[Claim], str]]) -> list[str]:
    lines = []
    for c in claims:
        lines += [f"### {c.key}: **{c.verdict}**", "", f"*{c.text}*", ""]
        if c.comparisons:
            lines += [
                "| comparison | paper reduction | our reduction | ours: proposed | ours: baseline | beyond seed spread |",
                "|---|---|---|---|---|---|",
            ]
            for cmp in c.comparisons:
                lines.append(
                    f"| {cmp.label} | {_pct(cmp.paper_reduction)} | {_pct(cmp.ours_reduction)} | "
                    f"{cmp.ours_proposed.text(3)} | {cmp.ours_baseline.text(3)} | "
                    f"{'yes' if cmp.distinguishable else 'no'} |"
                )
            lines.append("")
        reason = reasons.get(c.key)
        if reason is not None:
            lines += [reason(c), ""]
    return lines
